// depthmot-eval: TrackEval-identical MOT metrics of tracker results (see apps/eval_protocols.h).
#include <cstdio>
#include <string>
#include <vector>

#include "apps/eval_protocols.h"
#include "apps/heap.h"

int main(int argc, char** argv) {
  depthmot::apps::use_batch_heap(512ull << 20);
  std::vector<std::string> args(argv + 1, argv + argc);
  std::string out, err;
  const int rc = depthmot::apps::run_eval_cli(args, out, err);
  std::fputs(out.c_str(), stdout);
  std::fputs(err.c_str(), stderr);
  return rc;
}
