/*
 * insn_count: a QEMU TCG plugin (API v1, QEMU 7.2) that counts the guest
 * instructions executed between two marker functions of the firmware
 * (docs/firmware.md, "Measurements"; firmware/src/markers.rs).
 *
 *   qemu-system-arm ... -d plugin -D LOG \
 *       -plugin ./libinsn_count.so,begin=0xADDR,end=0xADDR
 *
 * Every instruction gets an inline "add 1" to one 64-bit counter (exact: one
 * count per instruction executed, IT-block instructions whose condition fails
 * included), and the first instruction of each marker gets a callback. Each
 * time the end marker is entered after the begin marker, the plugin prints
 *
 *   insn_count interval <n> <instructions from entering begin to entering end>
 *
 * and at exit "insn_count total <all instructions>". Thumb bit 0 of the marker
 * addresses is ignored. Deterministic: TCG executes the guest exactly, no
 * timing is involved.
 *
 * With profile=FILE the plugin also counts, per guest address, the
 * instructions executed inside intervals and writes "0xADDR COUNT" lines to
 * FILE at exit (firmware/profile.sh maps them to functions); only=N limits
 * that to interval N. Slower: one callback per instruction.
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qemu-plugin-api.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t count;      /* instructions executed so far */
static uint64_t begin_addr; /* marker addresses, bit 0 cleared */
static uint64_t end_addr;
static uint64_t started;    /* count when begin was entered */
static bool open_interval;
static unsigned intervals;

/* Per-address counts of profile mode: open addressing on the address. */
#define PROFILE_SLOTS (1u << 18)
struct slot {
    uint64_t pc;
    uint64_t n;
};
static struct slot *profile;
static const char *profile_path;
static long profile_only = -1; /* profile only interval N (only=N), -1: every interval */

static struct slot *slot_of(uint64_t pc)
{
    uint64_t h = (pc >> 1) * 0x9E3779B97F4A7C15ull;
    for (uint32_t i = 0; i < PROFILE_SLOTS; i++) {
        struct slot *s = &profile[((uint32_t)(h >> 46) + i) & (PROFILE_SLOTS - 1)];
        if (s->pc == pc || s->pc == 0) {
            s->pc = pc;
            return s;
        }
    }
    return NULL;
}

static void on_profiled(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    if (open_interval && (profile_only < 0 || (long)intervals == profile_only)) {
        ((struct slot *)udata)->n++;
    }
}

static void on_begin(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    started = count;
    open_interval = true;
}

static void on_end(unsigned int vcpu, void *udata)
{
    char line[96];
    (void)vcpu;
    (void)udata;
    if (!open_interval) {
        return;
    }
    open_interval = false;
    snprintf(line, sizeof line, "insn_count interval %u %" PRIu64 "\n",
             intervals++, count - started);
    qemu_plugin_outs(line);
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t n = qemu_plugin_tb_n_insns(tb);
    (void)id;
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        qemu_plugin_register_vcpu_insn_exec_inline(
            insn, QEMU_PLUGIN_INLINE_ADD_U64, &count, 1);
        if (profile != NULL) {
            struct slot *s = slot_of(pc | 1); /* | 1: address 0 stays "empty" */
            if (s != NULL) {
                qemu_plugin_register_vcpu_insn_exec_cb(
                    insn, on_profiled, QEMU_PLUGIN_CB_NO_REGS, s);
            }
        }
        if (pc == begin_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin,
                                                   QEMU_PLUGIN_CB_NO_REGS, NULL);
        } else if (pc == end_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end,
                                                   QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
    }
}

static void on_plugin_exit(qemu_plugin_id_t id, void *udata)
{
    char line[64];
    (void)id;
    (void)udata;
    snprintf(line, sizeof line, "insn_count total %" PRIu64 "\n", count);
    qemu_plugin_outs(line);
    if (profile != NULL) {
        FILE *f = fopen(profile_path, "w");
        if (f == NULL) {
            fprintf(stderr, "insn_count: cannot write %s\n", profile_path);
            return;
        }
        for (uint32_t i = 0; i < PROFILE_SLOTS; i++) {
            if (profile[i].n != 0) {
                fprintf(f, "0x%" PRIx64 " %" PRIu64 "\n", profile[i].pc & ~(uint64_t)1,
                        profile[i].n);
            }
        }
        fclose(f);
    }
}

static bool parse_addr(const char *arg, const char *key, uint64_t *out)
{
    size_t k = strlen(key);
    if (strncmp(arg, key, k) != 0 || arg[k] != '=') {
        return false;
    }
    *out = strtoull(arg + k + 1, NULL, 0) & ~(uint64_t)1;
    return true;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id,
                                           const qemu_info_t *info, int argc,
                                           char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "only=", 5) == 0) {
            profile_only = strtol(argv[i] + 5, NULL, 10);
        } else if (strncmp(argv[i], "profile=", 8) == 0) {
            profile_path = argv[i] + 8;
            profile = calloc(PROFILE_SLOTS, sizeof *profile);
            if (profile == NULL) {
                return -1;
            }
        } else if (!parse_addr(argv[i], "begin", &begin_addr) &&
                   !parse_addr(argv[i], "end", &end_addr)) {
            fprintf(stderr, "insn_count: unknown argument %s\n", argv[i]);
            return -1;
        }
    }
    if (begin_addr == 0 || end_addr == 0 || begin_addr == end_addr) {
        fprintf(stderr, "insn_count: need begin=ADDR,end=ADDR (distinct)\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, on_plugin_exit, NULL);
    return 0;
}
