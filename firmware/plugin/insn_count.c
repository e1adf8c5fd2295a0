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
        if (!parse_addr(argv[i], "begin", &begin_addr) &&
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
