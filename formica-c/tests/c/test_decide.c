/* test_decide.c: the C interface from C, on the host (formica-c/check.sh builds it with the
 * host cc against the host libformica.a).
 *
 *   test_decide                       checks the entry points on a hand-made scenario and
 *                                     their refusals (NULL, alignment, lengths, fallback)
 *   test_decide WEIGHTS INPUT         decides the tasks message INPUT (a firmware/inputs file)
 *                                     with the weight blob WEIGHTS ("-" for none: fallback)
 *                                     and prints the report (check.sh compares it with
 *                                     firmware/expected/)
 *   test_decide --id WEIGHTS INPUT    the same with formica_decide_id, the robot's ID the
 *                                     message's robot index (built with -DFORMICA_IDS)
 * Exit status 0 when every check passed. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formica.h"

static int failures = 0;
#define CHECK(cond)                                                        \
  do {                                                                     \
    if (!(cond)) {                                                         \
      fprintf(stderr, "FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);      \
      failures++;                                                          \
    }                                                                      \
  } while (0)

/* caller-owned memory: one arena and one scratch, no allocator needed by the library */
static _Alignas(16) unsigned char arena[16384];
static _Alignas(16) unsigned char scratch[73728]; /* formica_id_sizes(4096) */
static _Alignas(4) unsigned char payload[4096 * 12 + 64];

static size_t read_file(const char *path, unsigned char *buf, size_t cap) {
  FILE *f = fopen(path, "rb");
  if (!f) return 0;
  size_t n = fread(buf, 1, cap, f);
  fclose(f);
  return n;
}

static int self_test(void) {
  struct FormicaSizes sz;
  CHECK(formica_sizes(64, &sz) == FORMICA_STATUS_OK);
  CHECK(sz.arena_bytes <= sizeof arena && sz.scratch_bytes == 640 && sz.scratch_align == 4);
  CHECK(formica_sizes(0, &sz) == FORMICA_STATUS_CAPACITY_OUT_OF_RANGE);
  CHECK(formica_sizes(64, NULL) == FORMICA_STATUS_NULL_POINTER);
  CHECK(formica_version() == 0x000100);
  CHECK(formica_blob_format_version() == 2);
  CHECK(strcmp(formica_status_message(FORMICA_STATUS_FALLBACK),
               "fallback: decided with the analytic rule (no valid weights)") == 0);
  CHECK(strcmp(formica_status_message(9999), "unknown status") == 0);

  /* refusals before init */
  CHECK(formica_init(NULL, sizeof arena, 64, NULL, 0) == FORMICA_STATUS_NULL_POINTER);
  CHECK(formica_init(arena + 1, sizeof arena - 1, 64, NULL, 0) == FORMICA_STATUS_MISALIGNED);
  CHECK(formica_init(arena, 8, 64, NULL, 0) == FORMICA_STATUS_BUFFER_TOO_SMALL);
  CHECK(formica_init(arena, sizeof arena, 70000, NULL, 0) ==
        FORMICA_STATUS_CAPACITY_OUT_OF_RANGE);
  CHECK(formica_weights_status(arena) == FORMICA_STATUS_NOT_INITIALISED);

  /* no weights: fallback */
  CHECK(formica_init(arena, sizeof arena, 4, NULL, 0) == FORMICA_STATUS_FALLBACK);
  CHECK(formica_weights_status(arena) == FORMICA_STATUS_BLOB_TRUNCATED);
  CHECK(strcmp(formica_model_name(arena), "amf-paper") == 0);

  /* the core's doc example: 300 x 200, N = 16, two tasks, C = 0.5: only task 1 fits */
  struct FormicaWorld world = {300.0f, 200.0f, 16, 0.5f};
  struct FormicaRobot me = {0.0f, 0.0f, 0.5f};
  struct FormicaTask tasks[2] = {{10.0f, 0.0f, 6.0f}, {30.0f, 0.0f, 6.0f}};
  uint16_t chosen[4] = {7, 7, 7, 7};
  uint32_t count = 99;
  float bids[2], h[2];
  enum FormicaStatus s = formica_decide(arena, &world, &me, tasks, 2, scratch, sizeof scratch,
                                        chosen, 4, &count, bids, h, 2);
  CHECK(s == FORMICA_STATUS_FALLBACK);
  CHECK(count == 1 && chosen[0] == 1);
  CHECK(bids[0] > 0.57f && bids[0] < 0.572f && h[0] == 0.0f);

  /* refused decisions leave the outputs as they were */
  count = 42;
  chosen[0] = 5;
  CHECK(formica_decide(arena, NULL, &me, tasks, 2, scratch, sizeof scratch, chosen, 4, &count,
                       NULL, NULL, 0) == FORMICA_STATUS_NULL_POINTER);
  CHECK(formica_decide(arena, &world, &me, tasks, 5, scratch, sizeof scratch, chosen, 8,
                       &count, NULL, NULL, 0) == FORMICA_STATUS_TOO_MANY_TASKS);
  CHECK(formica_decide(arena, &world, &me, tasks, 2, scratch, 4, chosen, 4, &count, NULL,
                       NULL, 0) == FORMICA_STATUS_BUFFER_TOO_SMALL);
  CHECK(formica_decide(arena, &world, &me, tasks, 2, scratch + 2, 1000, chosen, 4, &count,
                       NULL, NULL, 0) == FORMICA_STATUS_MISALIGNED);
  CHECK(formica_decide(arena, &world, &me, tasks, 2, scratch, sizeof scratch, chosen, 4,
                       &count, bids, NULL, 1) == FORMICA_STATUS_BUFFER_TOO_SMALL);
  struct FormicaTask bad[2] = {{10.0f, 0.0f, 6.0f}, {30.0f, 0.0f, 0.0f / 0.0f}};
  CHECK(formica_decide(arena, &world, &me, bad, 2, scratch, sizeof scratch, chosen, 4, &count,
                       NULL, NULL, 0) == FORMICA_STATUS_INVALID_TASK);
  char line[256];
  size_t n = 0;
  CHECK(formica_status_write(arena, FORMICA_STATUS_INVALID_TASK, line, sizeof line, &n) ==
        FORMICA_STATUS_OK);
  line[n < sizeof line ? n : sizeof line - 1] = 0;
  CHECK(strstr(line, "error core: task 1: task reward is NaN or infinite") != NULL);
  struct FormicaRobot outside = {301.0f, 0.0f, 0.5f};
  CHECK(formica_decide(arena, &world, &outside, tasks, 2, scratch, sizeof scratch, chosen, 4,
                       &count, NULL, NULL, 0) == FORMICA_STATUS_INVALID_ROBOT);
  CHECK(count == 42 && chosen[0] == 5);
  /* an arena that was never initialised */
  static _Alignas(16) unsigned char other[16384];
  CHECK(formica_decide(other, &world, &me, tasks, 2, scratch, sizeof scratch, chosen, 4,
                       &count, NULL, NULL, 0) == FORMICA_STATUS_NOT_INITIALISED);
#if defined(FORMICA_IDS)
  /* robots that know their ID: no weights, so id-deal decides (or greedy for a refused ID) */
  CHECK(formica_id_sizes(64, &sz) == FORMICA_STATUS_OK);
  CHECK(sz.scratch_bytes == 1088 && sz.scratch_align == 8);
  CHECK(formica_id_sizes(4096, &sz) == FORMICA_STATUS_OK && sz.scratch_bytes <= sizeof scratch);
  struct FormicaWorld two = {300.0f, 200.0f, 2, 0.5f};
  count = 99;
  s = formica_decide_id(arena, &two, &me, 1, tasks, 2, scratch, sizeof scratch, chosen, 4, &count,
                        bids, h, 2);
  CHECK(s == FORMICA_STATUS_FALLBACK && count == 1);
  s = formica_decide_id(arena, &two, &me, 2, tasks, 2, scratch, sizeof scratch, chosen, 4, &count,
                        bids, h, 2);
  CHECK(s == FORMICA_STATUS_ROSTER_REFUSED && formica_status_is_ok(s) && count == 1 &&
        chosen[0] == 1 && h[0] == 0.0f);
  count = 42;
  CHECK(formica_decide_id(arena, &two, &me, 0, tasks, 2, scratch + 4, 1000, chosen, 4, &count,
                          NULL, NULL, 0) == FORMICA_STATUS_MISALIGNED);
  CHECK(formica_decide_id(arena, &two, &me, 0, tasks, 2, scratch, 16, chosen, 4, &count, NULL,
                          NULL, 0) == FORMICA_STATUS_BUFFER_TOO_SMALL);
  CHECK(count == 42);
#endif
  return failures;
}

static int decide_file(int ids, const char *weights, const char *input) {
  static unsigned char blob[1 << 16];
  size_t blob_len = 0;
  if (strcmp(weights, "-") != 0) blob_len = read_file(weights, blob, sizeof blob);
  size_t len = read_file(input, payload, sizeof payload);
  struct FormicaInputHeader hd;
  const struct FormicaTask *tasks = NULL;
  enum FormicaStatus s = formica_input_parse(payload, len, &hd, &tasks);
  if (s != FORMICA_STATUS_OK) {
    printf("status %s\n", formica_status_message(s));
    return 1;
  }
  s = formica_init(arena, sizeof arena, 4096, blob_len ? blob : NULL, blob_len);
  if (!formica_status_is_ok(s)) return 2;
  static uint16_t chosen[4096];
  static float bids[4096], h[4096];
  uint32_t count = 0;
#if defined(FORMICA_IDS)
  if (ids)
    s = formica_decide_id(arena, &hd.world, &hd.robot, hd.robot_index, tasks, hd.tasks, scratch,
                          sizeof scratch, chosen, 4096, &count, bids, h, 4096);
  else
#else
  if (ids) return 2;
#endif
    s = formica_decide(arena, &hd.world, &hd.robot, tasks, hd.tasks, scratch, sizeof scratch,
                       chosen, 4096, &count, bids, h, 4096);
  static char text[65536];
  size_t n = 0;
  if (!formica_status_is_ok(s)) {
    formica_status_write(arena, s, text, sizeof text, &n);
    fwrite(text, 1, n, stdout);
    return 1;
  }
  if (formica_report_write(arena, &hd, chosen, count, bids, h, hd.tasks, text, sizeof text,
                           &n) != FORMICA_STATUS_OK)
    return 2;
  fwrite(text, 1, n, stdout);
  return 0;
}

int main(int argc, char **argv) {
  if (argc == 3) return decide_file(0, argv[1], argv[2]);
  if (argc == 4 && strcmp(argv[1], "--id") == 0) return decide_file(1, argv[2], argv[3]);
  int f = self_test();
  printf("test_decide: %d failed\n", f);
  return f != 0;
}
