/* MPI_Bcast timing for bench/netcluster.sh (docs/netcluster.md): rank 0 broadcasts --mib MiB
 * (default 100) --repeat times (default 3); each time is from a barrier until every rank holds
 * the data (a barrier after), and the bytes are checked on every rank. Rank 0 prints one line per
 * repeat, and every rank's hostname (distinct hostnames: MPICH sees distinct nodes).
 *   mpiexec -n 3 pprt-bcast-bench [--mib N] [--repeat K] */
#include <mpi.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  long mib = 100, repeat = 3;
  for (int i = 1; i < argc; ++i) {
    char* end = NULL;
    if (i + 1 < argc && strcmp(argv[i], "--mib") == 0) mib = strtol(argv[++i], &end, 10);
    else if (i + 1 < argc && strcmp(argv[i], "--repeat") == 0) repeat = strtol(argv[++i], &end, 10);
    else {
      if (rank == 0) fprintf(stderr, "pprt-bcast-bench: unknown argument '%s' (--mib N, --repeat K)\n", argv[i]);
      MPI_Abort(MPI_COMM_WORLD, 2);
    }
    if (!end || *end || mib < 1 || mib > 16384 || repeat < 1 || repeat > 100) {
      if (rank == 0) fprintf(stderr, "pprt-bcast-bench: --mib 1..16384, --repeat 1..100\n");
      MPI_Abort(MPI_COMM_WORLD, 2);
    }
  }
  const size_t bytes = (size_t)mib << 20;
  unsigned char* buf = malloc(bytes);
  if (!buf) MPI_Abort(MPI_COMM_WORLD, 3);
  char host[256] = {0}, *hosts = malloc(256 * (size_t)size);
  gethostname(host, sizeof host - 1);
  MPI_Gather(host, 256, MPI_CHAR, hosts, 256, MPI_CHAR, 0, MPI_COMM_WORLD);
  if (rank == 0) {
    printf("ranks:");
    for (int r = 0; r < size; ++r) printf(" %d@%s", r, hosts + 256 * r);
    printf("\n");
  }
  int bad = 0;
  for (long k = 0; k < repeat; ++k) {
    for (size_t i = 0; i < bytes; i += 4096) buf[i] = rank == 0 ? (unsigned char)(i / 4096 + k) : 0;
    MPI_Barrier(MPI_COMM_WORLD);
    const double t0 = MPI_Wtime();
    /* In pieces of at most 1 GiB: MPI counts are int. */
    for (size_t off = 0; off < bytes; off += (size_t)1 << 30) {
      size_t n = bytes - off < ((size_t)1 << 30) ? bytes - off : (size_t)1 << 30;
      MPI_Bcast(buf + off, (int)n, MPI_BYTE, 0, MPI_COMM_WORLD);
    }
    MPI_Barrier(MPI_COMM_WORLD);
    const double s = MPI_Wtime() - t0;
    for (size_t i = 0; i < bytes; i += 4096) bad |= buf[i] != (unsigned char)(i / 4096 + k);
    int anyBad = 0;
    MPI_Reduce(&bad, &anyBad, 1, MPI_INT, MPI_MAX, 0, MPI_COMM_WORLD);
    if (rank == 0)
      printf("bcast %ld MiB to %d receivers: %.3f s, %.1f MB/s per receiver%s\n", mib, size - 1, s, bytes / s / 1e6,
             anyBad ? " CORRUPT" : "");
    bad |= anyBad;
  }
  free(buf);
  free(hosts);
  MPI_Finalize();
  return bad ? 1 : 0;
}
