#include "cluster/timeline.h"

#include <cstdio>

#include "core/common.h"
#include "io/pprt_file.h"

namespace pprt::cluster {

void writeTimelineCsv(const std::string& path, const std::vector<Interval>& v) {
  writeAtomically(path, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + path);
    std::fprintf(f, "rank,level,pass,bounce,start_ms,end_ms\n");
    for (const Interval& i : v)
      std::fprintf(f, "%d,%d,%s,%d,%.3f,%.3f\n", i.rank, i.level, i.pass.c_str(), i.bounce, i.startMs, i.endMs);
    if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

void writePublicationsCsv(const std::string& path, const std::vector<Publication>& pubs) {
  writeAtomically(path, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + path);
    std::fprintf(f, "level,directions,mode,published_ms\n");
    for (const Publication& p : pubs) std::fprintf(f, "%d,%d,%s,%.3f\n", p.level, p.cells, p.mode.c_str(), p.ms);
    if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

}  // namespace pprt::cluster
