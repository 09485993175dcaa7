// The cluster timeline (docs/cluster.md, the paper's Figure 7): per rank, the busy intervals of each pass
// and level, as CSV, plus each level's publication time (the paper's Table 2); bench/plot_timeline.py
// draws the figure from the two CSVs.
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

}  // namespace pprt::cluster
