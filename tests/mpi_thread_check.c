/* LD_PRELOAD shim for tests/cli_cluster.sh: counts the MPI calls pprt-cluster makes (every MPI
 * function it uses, through the PMPI profiling interface) and how many come from a thread other
 * than the one that called MPI_Init_thread. pprt-cluster asks for MPI_THREAD_FUNNELED, which makes
 * any such call undefined behaviour; the test asserts the count is zero. At MPI_Finalize each rank
 * prints one line on stderr:
 *   mpi-thread-check: rank R: N calls, M from other threads (first: MPI_Xxx)
 * (also printed at MPI_Abort, which a failing job reaches instead). */
#include <mpi.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>

static pthread_t main_thread;
static atomic_int have_main;
static atomic_long calls, foreign;
static _Atomic(const char*) first_foreign;

static void note(const char* name) {
  atomic_fetch_add(&calls, 1);
  if (atomic_load(&have_main) && !pthread_equal(pthread_self(), main_thread)) {
    const char* none = NULL;
    atomic_compare_exchange_strong(&first_foreign, &none, name);
    atomic_fetch_add(&foreign, 1);
  }
}

static void report(void) {
  int rank = -1;
  PMPI_Comm_rank(MPI_COMM_WORLD, &rank);
  const char* first = atomic_load(&first_foreign);
  fprintf(stderr, "mpi-thread-check: rank %d: %ld calls, %ld from other threads%s%s%s\n", rank,
          (long)atomic_load(&calls), (long)atomic_load(&foreign), first ? " (first: " : "", first ? first : "",
          first ? ")" : "");
  fflush(stderr);
}

int MPI_Init_thread(int* argc, char*** argv, int required, int* provided) {
  main_thread = pthread_self();
  atomic_store(&have_main, 1);
  note("MPI_Init_thread");
  return PMPI_Init_thread(argc, argv, required, provided);
}
int MPI_Finalize(void) {
  note("MPI_Finalize");
  report();
  return PMPI_Finalize();
}
int MPI_Abort(MPI_Comm comm, int code) {
  note("MPI_Abort");
  report();
  return PMPI_Abort(comm, code);
}
double MPI_Wtime(void) {
  note("MPI_Wtime");
  return PMPI_Wtime();
}
int MPI_Comm_rank(MPI_Comm c, int* r) {
  note("MPI_Comm_rank");
  return PMPI_Comm_rank(c, r);
}
int MPI_Comm_size(MPI_Comm c, int* s) {
  note("MPI_Comm_size");
  return PMPI_Comm_size(c, s);
}
int MPI_Comm_dup(MPI_Comm c, MPI_Comm* n) {
  note("MPI_Comm_dup");
  return PMPI_Comm_dup(c, n);
}
int MPI_Comm_free(MPI_Comm* c) {
  note("MPI_Comm_free");
  return PMPI_Comm_free(c);
}
int MPI_Comm_split_type(MPI_Comm c, int t, int k, MPI_Info i, MPI_Comm* n) {
  note("MPI_Comm_split_type");
  return PMPI_Comm_split_type(c, t, k, i, n);
}
int MPI_Comm_set_errhandler(MPI_Comm c, MPI_Errhandler e) {
  note("MPI_Comm_set_errhandler");
  return PMPI_Comm_set_errhandler(c, e);
}
int MPI_Error_string(int code, char* s, int* n) {
  note("MPI_Error_string");
  return PMPI_Error_string(code, s, n);
}
int MPI_Barrier(MPI_Comm c) {
  note("MPI_Barrier");
  return PMPI_Barrier(c);
}
int MPI_Allreduce(const void* s, void* r, int n, MPI_Datatype t, MPI_Op op, MPI_Comm c) {
  note("MPI_Allreduce");
  return PMPI_Allreduce(s, r, n, t, op, c);
}
int MPI_Allgather(const void* s, int sn, MPI_Datatype st, void* r, int rn, MPI_Datatype rt, MPI_Comm c) {
  note("MPI_Allgather");
  return PMPI_Allgather(s, sn, st, r, rn, rt, c);
}
int MPI_Ibcast(void* b, int n, MPI_Datatype t, int root, MPI_Comm c, MPI_Request* q) {
  note("MPI_Ibcast");
  return PMPI_Ibcast(b, n, t, root, c, q);
}
int MPI_Isend(const void* b, int n, MPI_Datatype t, int d, int tag, MPI_Comm c, MPI_Request* q) {
  note("MPI_Isend");
  return PMPI_Isend(b, n, t, d, tag, c, q);
}
int MPI_Irecv(void* b, int n, MPI_Datatype t, int s, int tag, MPI_Comm c, MPI_Request* q) {
  note("MPI_Irecv");
  return PMPI_Irecv(b, n, t, s, tag, c, q);
}
int MPI_Recv(void* b, int n, MPI_Datatype t, int s, int tag, MPI_Comm c, MPI_Status* st) {
  note("MPI_Recv");
  return PMPI_Recv(b, n, t, s, tag, c, st);
}
int MPI_Iprobe(int s, int tag, MPI_Comm c, int* f, MPI_Status* st) {
  note("MPI_Iprobe");
  return PMPI_Iprobe(s, tag, c, f, st);
}
int MPI_Testall(int n, MPI_Request q[], int* f, MPI_Status st[]) {
  note("MPI_Testall");
  return PMPI_Testall(n, q, f, st);
}
int MPI_Request_free(MPI_Request* q) {
  note("MPI_Request_free");
  return PMPI_Request_free(q);
}
