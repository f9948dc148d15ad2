// depthmot-track: multi-object tracking of a video, an image folder or a MOTChallenge / VisDrone / UAVDT
// sequence, from given detections or from a FairMOT / DepthMOT network.
#include <omp.h>

#include <cstdio>

#include "apps/cli/cli.h"
#include "apps/pipeline/track_options.h"

int main(int argc, char** argv) {
  using namespace depthmot;
  pipeline::TrackOptions o;
  cli::Parser p(
      "depthmot-track", "[INPUT] (--detections DET.txt | --weights CKPT --arch A) [options]",
      "Tracks the objects of INPUT with ByteTrack, DepthMOT's tracker or SORT, from given detections "
      "or from a FairMOT / DepthMOT network, and writes MOTChallenge or VisDrone result rows. With "
      "--detections alone INPUT is optional.");
  pipeline::declare_track_options(p, o);
  return cli::run(argc, argv, p, [&] {
    pipeline::check_track_options(o);
    if (o.threads > 0) omp_set_num_threads(o.threads);
    const pipeline::TrackSummary s = pipeline::run_tracking(o);
    if (!o.quiet) std::fprintf(stderr, "%s\n", s.describe().c_str());
    return cli::kExitOk;
  });
}
