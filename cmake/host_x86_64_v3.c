/* Configure-time check (CMakeLists.txt, PPRT_SIMD=AUTO): exit 0 when this CPU runs x86-64-v3 code. */
int main(void) {
  __builtin_cpu_init();
  return __builtin_cpu_supports("x86-64-v3") ? 0 : 1;
}
