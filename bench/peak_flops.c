// Measured peak double-precision throughput of one core, for the FLOP-limit figure of
// bench/train_vs_pytorch.sh: independent fused multiply-add chains (16 of 8 lanes for AVX-512,
// 12 of 4 lanes for AVX2: more chains than FMA latency x ports needs), so the loop is bound by
// the FMA ports alone. Each FMA counts 2 FLOP per lane. The figure is the best of many short
// runs (a loaded machine's time slicing only ever makes a run slower).
//   gcc -O2 -o peak_flops bench/peak_flops.c && ./peak_flops
// Prints "avx512 GFLOPS" and "avx2 GFLOPS" lines (x86-64 only; a path the CPU lacks is
// skipped).
#include <stdio.h>
#include <time.h>
#if defined(__x86_64__)
#include <immintrin.h>
static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}
__attribute__((target("avx512f,fma"))) static double f512(long n) {
    __m512d a[16], b = _mm512_set1_pd(0.999999), c = _mm512_set1_pd(1e-7);
    for (int i = 0; i < 16; i++) a[i] = _mm512_set1_pd(i);
    for (long k = 0; k < n; k++) {
#pragma GCC unroll 16
        for (int i = 0; i < 16; i++) a[i] = _mm512_fmadd_pd(a[i], b, c);
    }
    __m512d s = a[0];
    for (int i = 1; i < 16; i++) s = _mm512_add_pd(s, a[i]);
    return _mm512_reduce_add_pd(s);
}
__attribute__((target("avx2,fma"))) static double f256(long n) {
    __m256d a[12], b = _mm256_set1_pd(0.999999), c = _mm256_set1_pd(1e-7);
    for (int i = 0; i < 12; i++) a[i] = _mm256_set1_pd(i);
    for (long k = 0; k < n; k++) {
#pragma GCC unroll 12
        for (int i = 0; i < 12; i++) a[i] = _mm256_fmadd_pd(a[i], b, c);
    }
    __m256d s = a[0];
    for (int i = 1; i < 12; i++) s = _mm256_add_pd(s, a[i]);
    double o[4];
    _mm256_storeu_pd(o, s);
    return o[0] + o[1] + o[2] + o[3];
}
int main(void) {
    const long n = 2000000;
    double b512 = 1e9, b256 = 1e9, sink = 0;
    int has512 = __builtin_cpu_supports("avx512f");
    int has256 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    for (int r = 0; r < 60; r++) {
        double t;
        if (has512) {
            t = now();
            sink += f512(n);
            t = now() - t;
            if (t < b512) b512 = t;
        }
        if (has256) {
            t = now();
            sink += f256(n);
            t = now() - t;
            if (t < b256) b256 = t;
        }
    }
    if (has512) printf("avx512 GFLOPS %.1f\n", n * 16.0 * 8 * 2 / b512 * 1e-9);
    if (has256) printf("avx2 GFLOPS %.1f\n", n * 12.0 * 4 * 2 / b256 * 1e-9);
    return sink == 42.0;
}
#else
int main(void) { return 0; }
#endif
