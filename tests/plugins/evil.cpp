// A library that must never be loaded by naming it from a scene: its
// constructor leaves a mark (the file $SPANGLE_TEST_MARKER) when it runs.
// It has no spangle entry point and no name index.
#include <cstdio>
#include <cstdlib>

__attribute__((constructor)) static void leaveMark() {
  if (const char* m = std::getenv("SPANGLE_TEST_MARKER")) {
    if (FILE* f = std::fopen(m, "w")) {
      std::fputs("loaded\n", f);
      std::fclose(f);
    }
  }
}
