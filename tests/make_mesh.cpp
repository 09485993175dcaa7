// pprt-test-mesh: writes one of the tests' procedural meshes (tests/shapes.h) through OpenMesh, so the
// CLI tests bake files the suite made itself.
//   pprt-test-mesh SHAPE OUT.{ply,obj,off,stl} [--binary]
//   SHAPE: bumpy:S (bumpy(S) on a ground plane), bumpy-alone:S, torus, open-box, icosphere:S
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

#include "shapes.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s SHAPE OUT [--binary]\n", argv[0]);
    return 2;
  }
  const std::string shape = argv[1], out = argv[2];
  const bool binary = argc > 3 && std::strcmp(argv[3], "--binary") == 0;
  const size_t colon = shape.find(':');
  const std::string kind = shape.substr(0, colon);
  const int detail = colon == std::string::npos ? 3 : std::atoi(shape.c_str() + colon + 1);
  try {
    pprt_test::Mesh m;
    if (kind == "bumpy") m = pprt_test::bumpy(detail, true);
    else if (kind == "bumpy-alone") m = pprt_test::bumpy(detail, false);
    else if (kind == "torus") m = pprt_test::torus(1.0, 0.4, 48, 24);
    else if (kind == "open-box") m = pprt_test::openBox(2.0, 8, 0.26, true);
    else if (kind == "icosphere") m = pprt_test::icosphere(detail);
    else {
      std::fprintf(stderr, "%s: unknown shape '%s'\n", argv[0], shape.c_str());
      return 2;
    }
    pprt_test::writeMesh(m, out, binary);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", argv[0], e.what());
    return 1;
  }
  return 0;
}
