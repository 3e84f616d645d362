// Where peers' states live, measured: a lockstep world and N robot processes woken by one futex
// broadcast per tick (as corral's clock), each robot reading PEERS peers' states per tick and
// writing its own. Three layouts:
//   packed: every robot's slot (one cache line) in one shared mapping, indexed by id;
//   paged:  every robot's slot in a mapping of its own (one page each), as a board per robot;
//   pairs:  one slot per (writer, reader) pair, the writer writing one for each of its PEERS
//           readers, as a publish-subscribe connection per pair: N x PEERS lines in all;
//   cas:    packed, but a reader checks its copy with a compare-and-swap of the sequence (old
//           for old), as iceoryx2 0.10's blackboard reader does (`UnrestrictedAtomicMgmt::load`),
//           so every read is a write to the writer's line.
// Nothing else differs. Prints ticks/s and the wall time per robot-tick.
// Build and run: gcc -O2 board-layout.c -o board-layout && ./board-layout MODE N TICKS PEERS
#define _GNU_SOURCE
#include <limits.h>
#include <linux/futex.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

typedef struct {
  _Alignas(64) _Atomic uint64_t seq;
  double x, y, xi_x, xi_y, c;
  uint64_t cluster;
} slot_t; // one cache line

typedef struct {
  _Alignas(64) _Atomic uint32_t tick;
  _Alignas(64) _Atomic uint32_t answered;
  _Alignas(64) _Atomic uint32_t stop;
} ctl_t;

static long futex(_Atomic uint32_t *a, int op, uint32_t v) {
  return syscall(SYS_futex, a, op, v, NULL, NULL, 0);
}

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

static void *shared(size_t bytes) {
  void *m = mmap(NULL, bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) {
    perror("mmap");
    exit(1);
  }
  memset(m, 0, bytes);
  return m;
}

int main(int argc, char **argv) {
  if (argc != 5 || (strcmp(argv[1], "packed") && strcmp(argv[1], "paged") && strcmp(argv[1], "pairs") && strcmp(argv[1], "cas"))) {
    fprintf(stderr, "usage: %s packed|paged|pairs|cas N TICKS PEERS\n", argv[0]);
    return 2;
  }
  int paged = !strcmp(argv[1], "paged"), pairs = !strcmp(argv[1], "pairs"),
      cas = !strcmp(argv[1], "cas");
  int n = atoi(argv[2]), ticks = atoi(argv[3]), peers = atoi(argv[4]);
  if (n < 2 || ticks < 1 || peers < 0 || peers >= n) {
    fprintf(stderr, "need N >= 2, TICKS >= 1, 0 <= PEERS < N\n");
    return 2;
  }
  ctl_t *ctl = shared(sizeof(ctl_t));
  slot_t **slot = malloc(n * sizeof(slot_t *));
  slot_t *packed = paged ? NULL : shared(n * (pairs ? n : 1) * sizeof(slot_t));
  for (int i = 0; i < n; i++) slot[i] = paged ? shared(4096) : &packed[i * (pairs ? n : 1)];
  for (int i = 0; i < n; i++) {
    if (fork() == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      uint32_t last = 0;
      for (;;) {
        uint32_t t;
        while ((t = atomic_load_explicit(&ctl->tick, memory_order_acquire)) == last)
          futex(&ctl->tick, FUTEX_WAIT, last);
        last = t;
        if (atomic_load(&ctl->stop)) _exit(0);
        double sx = 0, sy = 0;
        // PEERS consecutive ids after this robot: a leader's fellow leaders, a follower's
        // neighbours (ids near each other, as corral's are).
        for (int k = 1; k <= peers; k++) {
          // pairs: writer w's slot for reader r is slot[w][r].
          slot_t *s = pairs ? &slot[(i + k) % n][i] : slot[(i + k) % n];
          uint64_t q, again;
          do {
            q = atomic_load_explicit(&s->seq, memory_order_acquire);
            sx += s->xi_x * 1e-9;
            sy += s->xi_y * 1e-9;
            again = q;
            if (cas)
              atomic_compare_exchange_strong_explicit(&s->seq, &again, q, memory_order_acq_rel,
                                                      memory_order_acquire);
            else
              again = atomic_load_explicit(&s->seq, memory_order_acquire);
          } while (q != again);
        }
        for (int k = 1; k <= (pairs ? peers : 1); k++) {
          // pairs: this robot's readers are the PEERS robots before it.
          slot_t *me = pairs ? &slot[i][(i - k + n) % n] : slot[i];
          atomic_fetch_add_explicit(&me->seq, 1, memory_order_acq_rel);
          me->xi_x = sx + 1;
          me->xi_y = sy + 1;
          atomic_fetch_add_explicit(&me->seq, 1, memory_order_acq_rel);
        }
        if (atomic_fetch_add_explicit(&ctl->answered, 1, memory_order_acq_rel) + 1 == (uint32_t)n)
          futex(&ctl->answered, FUTEX_WAKE, 1);
      }
    }
  }
  double t0 = 0;
  for (int k = 1; k <= ticks + 50; k++) {
    if (k == 51) t0 = now();
    atomic_store(&ctl->answered, 0);
    atomic_store_explicit(&ctl->tick, k, memory_order_release);
    futex(&ctl->tick, FUTEX_WAKE, INT_MAX);
    uint32_t a;
    while ((a = atomic_load_explicit(&ctl->answered, memory_order_acquire)) != (uint32_t)n)
      futex(&ctl->answered, FUTEX_WAIT, a);
  }
  double el = now() - t0;
  atomic_store(&ctl->stop, 1);
  atomic_store(&ctl->tick, ticks + 52);
  futex(&ctl->tick, FUTEX_WAKE, INT_MAX);
  while (wait(NULL) > 0) {
  }
  printf("%s n=%d peers=%d ticks/s=%.1f us/robot-tick=%.3f\n", argv[1], n, peers, ticks / el,
         el / ticks / n * 1e6);
  return 0;
}
