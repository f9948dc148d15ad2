// depthmot-synth: synthetic drone sequences with exact depth, camera poses and VisDrone annotations
// (apps/synth_io.h).

#include <cstdio>
#include <exception>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/synth_io.h"

int main(int argc, char** argv) {
  using namespace depthmot::apps;
  try {
    const SynthOptions options = parse_synth_args(std::vector<std::string>(argv + 1, argv + argc));
    if (options.help) {
      std::fputs(synth_usage().c_str(), stdout);
      return 0;
    }
    const auto summaries = write_synth_dataset(options);
    for (const SynthSequenceSummary& s : summaries) {
      int objects = 0, annotated = 0;
      for (const auto& [name, n] : s.objects) objects += n;
      for (const auto& [name, n] : s.annotated) annotated += n;
      std::fprintf(stderr, "%s: %d frames, %d objects (%d annotated), %lld boxes, %zu jerks\n",
                   s.name.c_str(), s.frames, objects, annotated, static_cast<long long>(s.rows),
                   s.jerk_frames.size());
    }
    std::fprintf(stderr, "wrote %s/manifest.json\n", options.out.c_str());
    return 0;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "depthmot-synth: %s\n", e.what());
    return 1;
  }
}
