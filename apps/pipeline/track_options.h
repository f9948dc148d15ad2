#pragma once
// depthmot-track's options, declared once for the binary, its --help and --config, and the tests.
#include <string>
#include <vector>

#include "apps/cli/cli.h"
#include "apps/pipeline/tracking.h"

namespace depthmot::pipeline {

/// Declares every depthmot-track option on `p`, bound to the fields of `o` (their initial values are the
/// defaults), grouped as the help shows them: detections, tracker, camera motion, frames, output.
void declare_track_options(cli::Parser& p, TrackOptions& o);

/// Checks across options (exactly one of --detections / --weights, what --cmc and --render need, ...);
/// throws cli::UsageError naming the options.
void check_track_options(const TrackOptions& o);

/// declare + parse + check of the arguments after the program name (tests and tools); throws
/// cli::UsageError.
TrackOptions parse_track_options(const std::vector<std::string>& args);

}  // namespace depthmot::pipeline
