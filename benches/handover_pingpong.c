/* What a hand-over between two processes costs on this machine without iziman or iceoryx2 in
 * the way (BENCHMARKS.md, "Waking the other process: polling against a futex"): two processes
 * pass a turn back and forth through one word of shared memory, 200,000 times each, either
 * polling it with sched_yield between looks (mode 0, as iziman's agents poll their inboxes) or
 * sleeping on it with a futex (mode 1). The two CPU numbers pin the two processes.
 *
 *   gcc -O2 benches/handover_pingpong.c -o /tmp/pingpong
 *   /tmp/pingpong 0 0 0; /tmp/pingpong 0 0 1; /tmp/pingpong 1 0 0; /tmp/pingpong 1 0 1
 */
#define _GNU_SOURCE
#include <linux/futex.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static long futex(atomic_int *word, int op, int value) {
    return syscall(SYS_futex, word, op, value, NULL, NULL, 0);
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s MODE(0 yield, 1 futex) CPU_A CPU_B\n", argv[0]);
        return 2;
    }
    int mode = atoi(argv[1]), cpu_a = atoi(argv[2]), cpu_b = atoi(argv[3]);
    const int rounds = 200000;
    atomic_int *turn = mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    *turn = 0;
    pid_t child = fork();
    int me = child == 0 ? 1 : 0;
    cpu_set_t cpus;
    CPU_ZERO(&cpus);
    CPU_SET(me ? cpu_b : cpu_a, &cpus);
    sched_setaffinity(0, sizeof cpus, &cpus);
    double start = now();
    for (int i = 0; i < rounds; i++) {
        while (atomic_load(turn) != me) {
            if (mode == 0) {
                sched_yield();
            } else {
                futex(turn, FUTEX_WAIT, 1 - me);
            }
        }
        atomic_store(turn, 1 - me);
        if (mode == 1) {
            futex(turn, FUTEX_WAKE, 1);
        }
    }
    if (child != 0) {
        wait(NULL);
        printf("mode %d cpus %d/%d: %.2f us per hand-over\n", mode, cpu_a, cpu_b,
               (now() - start) / (2.0 * rounds) * 1e6);
    }
    return 0;
}
