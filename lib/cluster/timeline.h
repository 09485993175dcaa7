// The cluster timeline (docs/cluster.md, the paper's Figure 7): per rank, the busy intervals of each pass
// and level, as CSV and as a PNG; plus each level's publication time (the paper's Table 2).
#pragma once
#include <string>
#include <vector>

namespace pprt::cluster {

struct Interval {
  int rank = 0;
  int level = 0;
  int bounce = 0;       // IR bounce, 0 otherwise
  std::string pass;     // trace, ds, ir, bcast, master-ir, assemble, publish
  double startMs = 0, endMs = 0;  // since the common start (barrier after MPI_Init)
};

struct Publication {
  int level = 0;
  int cells = 0;
  std::string mode;  // V1 / V2
  double ms = 0;
};

void writeTimelineCsv(const std::string& path, const std::vector<Interval>& intervals);
void writePublicationsCsv(const std::string& path, const std::vector<Publication>& pubs);
// Rows are ranks (rank 0, the master, on top); light grey = trace/DS on workers, black = IR on the
// master, dark blue = IR on workers, orange = broadcasts; red ticks = level publications.
void drawTimelinePng(const std::string& path, const std::vector<Interval>& intervals,
                     const std::vector<Publication>& pubs, int ranks, const std::string& title);

}  // namespace pprt::cluster
