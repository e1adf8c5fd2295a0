/* main.c: FORMICA in a C firmware (docs/integration.md, "The C firmware").
 *
 * One robot: at reset it finds the weight blob in its own flash sector (WEIGHTS_ADDR, written
 * by QEMU's `-device loader` as a programmer would), initialises the core in its caller-owned
 * arena (a refused or missing blob: the analytic fallback), announces itself with an info
 * frame, then loops: read a frame from the UART, decide, write a report frame. A refused frame
 * or message gets a status frame and the previous decision stands. An END frame makes it
 * send its measurements and exit through semihosting (QEMU only).
 *
 * Memory is static and sized by CAPACITY (the build's task capacity): the arena, the scratch,
 * one frame buffer, two chosen-index buffers (the current and the previous decision), the bids
 * and the h values, the report text. The decision's stack is measured by painting.
 */
#include <stddef.h>
#include <stdint.h>

#include "board.h"
#include "formica.h"

#ifndef CAPACITY
#error "CAPACITY (the build's task capacity) must be defined"
#endif
#ifndef ARENA_BYTES
#error "ARENA_BYTES (formica_sizes' arena_bytes on this target, or more) must be defined"
#endif

#define MAX_PAYLOAD (FORMICA_INPUT_OVERHEAD + FORMICA_INPUT_TASK_BYTES * CAPACITY)
#define TEXT_BYTES (256 + 6 * CAPACITY)
#define STACK_PAINT 0xC0DE57ACu

static _Alignas(8) uint8_t arena[ARENA_BYTES];
#if defined(FORMICA_IDS)
/* the `ids` image: formica_decide_id, the robot's ID the message's robot index (formica_id_sizes:
 * the rule's 3 bytes a task, 8-aligned, then 14 of working memory the decision reuses) */
static _Alignas(8) uint8_t scratch[(3 * CAPACITY + 7) / 8 * 8 + 8 * CAPACITY +
                                   (2 * CAPACITY + 3) / 4 * 4 + 4 * CAPACITY];
#define SIZES formica_id_sizes
#else
static _Alignas(4) uint8_t scratch[(10 * CAPACITY + 3) / 4 * 4];
#define SIZES formica_sizes
#endif
/* header, payload, CRC: the payload starts at byte 12, 4-aligned, so tasks are read in place */
static _Alignas(4) uint8_t frame[FORMICA_FRAME_OVERHEAD + MAX_PAYLOAD];
static uint16_t chosen_buf[2][CAPACITY];
static float bids[CAPACITY];
static float hs[CAPACITY];
/* outgoing frames: the text is written at byte 12 and sealed in place */
static _Alignas(4) uint8_t out_frame[FORMICA_FRAME_OVERHEAD + TEXT_BYTES];
static char *const text = (char *)out_frame + FORMICA_FRAME_HEADER_LEN;

static uint16_t *previous = chosen_buf[0]; /* the decision that stands */
static uint32_t previous_count = 0;
static int have_previous = 0;

/* what the END frame reports */
static uint32_t decisions = 0, refusals = 0;
static uint32_t stack_max = 0;

extern uint32_t _stack_bottom; /* linker script: lowest stack address */

/* Instruction-count markers for QEMU's insn_count plugin (firmware/plugin): distinct bodies so
 * the linker cannot fold them. */
__attribute__((noinline)) void marker_begin(void) { __asm volatile("nop" ::: "memory"); }
__attribute__((noinline)) void marker_end(void) {
  __asm volatile("nop\n nop" ::: "memory");
}

/* Sends the len bytes of text as a frame of kind. */
static void send(uint8_t kind, size_t len) {
  size_t n = 0;
  if (formica_frame_seal(kind, out_frame, sizeof out_frame, len, &n) == FORMICA_STATUS_OK)
    board_write(out_frame, n);
}

static size_t put_str(char *dst, size_t at, size_t cap, const char *s) {
  while (*s && at < cap) dst[at++] = *s++;
  return at;
}

static size_t put_u32(char *dst, size_t at, size_t cap, uint32_t v) {
  char d[10];
  int n = 0;
  do {
    d[n++] = (char)('0' + v % 10);
    v /= 10;
  } while (v);
  while (n && at < cap) dst[at++] = d[--n];
  return at;
}

/* "status <name>: <message>\n" (+ the core's detail) and "kept chosen N: j j ...\n" or
 * "kept none\n": the previous decision stands. */
static void refuse(enum FormicaStatus s) {
  size_t n = 0;
  refusals++;
  if (formica_status_write(arena, (uint32_t)s, text, TEXT_BYTES, &n) != FORMICA_STATUS_OK)
    n = 0;
  if (have_previous) {
    n = put_str(text, n, TEXT_BYTES, "kept chosen ");
    n = put_u32(text, n, TEXT_BYTES, previous_count);
    n = put_str(text, n, TEXT_BYTES, ":");
    for (uint32_t i = 0; i < previous_count; i++) {
      n = put_str(text, n, TEXT_BYTES, " ");
      n = put_u32(text, n, TEXT_BYTES, previous[i]);
    }
    n = put_str(text, n, TEXT_BYTES, "\n");
  } else {
    n = put_str(text, n, TEXT_BYTES, "kept none\n");
  }
  send(FORMICA_FRAME_KIND_STATUS, n);
}

static uint32_t sp_now(void) {
  uint32_t sp;
  __asm volatile("mov %0, sp" : "=r"(sp));
  return sp;
}

/* Paints [_stack_bottom, sp - 32) so the next call's stack use can be read back. */
static void paint(void) {
  volatile uint32_t *p = &_stack_bottom;
  volatile uint32_t *top = (volatile uint32_t *)(sp_now() - 32);
  while (p < top) *p++ = STACK_PAINT;
}

/* Lowest stack word written since paint(). */
static uint32_t lowest_used(void) {
  const volatile uint32_t *p = &_stack_bottom;
  while (*p == STACK_PAINT) p++;
  return (uint32_t)p;
}

static void info_decision(uint32_t tasks, uint32_t stack) {
  struct FormicaSizes sz;
  size_t n = 0;
  if (SIZES(tasks ? tasks : 1, &sz) != FORMICA_STATUS_OK) return;
  n = put_str(text, n, TEXT_BYTES, "# decision tasks ");
  n = put_u32(text, n, TEXT_BYTES, tasks);
  n = put_str(text, n, TEXT_BYTES, " stack ");
  n = put_u32(text, n, TEXT_BYTES, stack);
  n = put_str(text, n, TEXT_BYTES, " arena ");
  n = put_u32(text, n, TEXT_BYTES, (uint32_t)sz.arena_bytes);
  n = put_str(text, n, TEXT_BYTES, " scratch ");
  n = put_u32(text, n, TEXT_BYTES, (uint32_t)sz.scratch_bytes);
  n = put_str(text, n, TEXT_BYTES, "\n");
  send(FORMICA_FRAME_KIND_INFO, n);
}

/* One tasks message in frame[12 ..]: decide and report, or refuse. */
static void on_tasks(uint32_t len) {
  struct FormicaInputHeader hd;
  const struct FormicaTask *tasks = 0;
  enum FormicaStatus s = formica_input_parse(frame + FORMICA_FRAME_HEADER_LEN, len, &hd, &tasks);
  if (s != FORMICA_STATUS_OK) {
    refuse(s);
    return;
  }
  uint16_t *next = previous == chosen_buf[0] ? chosen_buf[1] : chosen_buf[0];
  uint32_t count = 0;
  paint();
  uint32_t sp = sp_now();
  marker_begin();
#if defined(FORMICA_IDS)
  s = formica_decide_id(arena, &hd.world, &hd.robot, hd.robot_index, tasks, hd.tasks, scratch,
                        sizeof scratch, next, CAPACITY, &count, bids, hs, CAPACITY);
#else
  s = formica_decide(arena, &hd.world, &hd.robot, tasks, hd.tasks, scratch, sizeof scratch,
                     next, CAPACITY, &count, bids, hs, CAPACITY);
#endif
  marker_end();
  uint32_t stack = sp - lowest_used();
  if (stack > stack_max) stack_max = stack;
  if (!formica_status_is_ok((uint32_t)s)) {
    refuse(s);
    info_decision(hd.tasks, stack);
    return;
  }
  decisions++;
  previous = next;
  previous_count = count;
  have_previous = 1;
  size_t n = 0;
  if (formica_report_write(arena, &hd, next, count, bids, hs, hd.tasks, text, TEXT_BYTES, &n) ==
      FORMICA_STATUS_OK)
    send(FORMICA_FRAME_KIND_REPORT, n);
  info_decision(hd.tasks, stack);
}

static void read_exact(uint8_t *dst, uint32_t n) {
  for (uint32_t i = 0; i < n; i++) dst[i] = board_read();
}

static void finish(void) {
  struct FormicaSizes sz;
  size_t n = 0;
  formica_sizes(CAPACITY, &sz);
  n = put_str(text, n, TEXT_BYTES, "# end decisions ");
  n = put_u32(text, n, TEXT_BYTES, decisions);
  n = put_str(text, n, TEXT_BYTES, " refusals ");
  n = put_u32(text, n, TEXT_BYTES, refusals);
  n = put_str(text, n, TEXT_BYTES, " stack_max ");
  n = put_u32(text, n, TEXT_BYTES, stack_max);
  n = put_str(text, n, TEXT_BYTES, " capacity ");
  n = put_u32(text, n, TEXT_BYTES, CAPACITY);
  n = put_str(text, n, TEXT_BYTES, " arena ");
  n = put_u32(text, n, TEXT_BYTES, (uint32_t)sz.arena_bytes);
  n = put_str(text, n, TEXT_BYTES, "\n");
  send(FORMICA_FRAME_KIND_INFO, n);
  board_exit(0);
}

int main(void) {
  board_init();
  /* the weights' own flash sector: blob at its start, erased bytes after it */
  size_t blob_len = 0;
  const uint8_t *region = (const uint8_t *)WEIGHTS_ADDR;
  enum FormicaStatus ext = formica_blob_extent(region, WEIGHTS_BYTES, &blob_len);
  struct FormicaSizes sz;
  if (SIZES(CAPACITY, &sz) != FORMICA_STATUS_OK || sz.arena_bytes > sizeof arena ||
      sz.scratch_bytes > sizeof scratch) {
    size_t m = put_str(text, 0, TEXT_BYTES, "# ready error: the arena needs ");
    m = put_u32(text, m, TEXT_BYTES, (uint32_t)sz.arena_bytes);
    m = put_str(text, m, TEXT_BYTES, " bytes (ARENA_BYTES)\n");
    send(FORMICA_FRAME_KIND_INFO, m);
    board_exit(3);
  }
  enum FormicaStatus s = formica_init(arena, sizeof arena, CAPACITY,
                                      ext == FORMICA_STATUS_OK ? region : 0,
                                      ext == FORMICA_STATUS_OK ? blob_len : 0);
  if (!formica_status_is_ok((uint32_t)s)) board_exit(4);
  /* "# ready" and how the weights were taken (fallback: why) */
  size_t n = 0;
  n = put_str(text, n, TEXT_BYTES, "# ready model ");
#if defined(FORMICA_IDS)
  n = put_str(text, n, TEXT_BYTES, formica_id_model_name(arena));
#else
  n = put_str(text, n, TEXT_BYTES, formica_model_name(arena));
#endif
  n = put_str(text, n, TEXT_BYTES, s == FORMICA_STATUS_FALLBACK ? " fallback " : " weights ");
  n = put_str(text, n, TEXT_BYTES,
              formica_status_message((uint32_t)(ext == FORMICA_STATUS_OK
                                                    ? formica_weights_status(arena)
                                                    : ext)));
  n = put_str(text, n, TEXT_BYTES, "\n");
  send(FORMICA_FRAME_KIND_INFO, n);

  for (;;) {
    /* header: resynchronise on the magic after garbage */
    read_exact(frame, FORMICA_FRAME_HEADER_LEN);
    uint8_t kind = 0;
    uint32_t len = 0;
    s = formica_frame_header(frame, FORMICA_FRAME_HEADER_LEN, MAX_PAYLOAD, &kind, &len);
    if (s == FORMICA_STATUS_FRAME_BAD_MAGIC || s == FORMICA_STATUS_FRAME_RESERVED_NOT_ZERO) {
      refuse(s);
      /* slide byte by byte until the 4 bytes at the front are the magic again */
      for (;;) {
        for (int i = 0; i < FORMICA_FRAME_HEADER_LEN - 1; i++) frame[i] = frame[i + 1];
        frame[FORMICA_FRAME_HEADER_LEN - 1] = board_read();
        if (frame[0] == 'F' && frame[1] == 'M' && frame[2] == 'F' && frame[3] == 'R') break;
      }
      s = formica_frame_header(frame, FORMICA_FRAME_HEADER_LEN, MAX_PAYLOAD, &kind, &len);
    }
    if (s == FORMICA_STATUS_FRAME_TOO_LONG || s == FORMICA_STATUS_FRAME_UNKNOWN_KIND) {
      refuse(s);
      for (uint64_t i = 0; i < (uint64_t)len + 4; i++) (void)board_read(); /* skip it */
      continue;
    }
    if (s != FORMICA_STATUS_OK) {
      refuse(s);
      continue;
    }
    read_exact(frame + FORMICA_FRAME_HEADER_LEN, len + 4);
    s = formica_frame_check(frame, FORMICA_FRAME_OVERHEAD + len);
    if (s != FORMICA_STATUS_OK) {
      refuse(s);
      continue;
    }
    if (kind == FORMICA_FRAME_KIND_END) finish();
    if (kind == FORMICA_FRAME_KIND_TASKS) {
      on_tasks(len);
    } else {
      refuse(FORMICA_STATUS_FRAME_UNKNOWN_KIND);
    }
  }
}
