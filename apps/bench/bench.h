#pragma once
// depthmot-bench subcommands (one source file each).

#include <string>
#include <vector>

#include "core/io/atomic_file.h"
#include "core/io/json.h"
#include "core/progress.h"

namespace depthmot::bench {

/// `depthmot-bench layers`: the conv / deconv / DCN layers of DLA-34 and ResNet-18 (apps/bench/layers.cpp).
int bench_layers(int argc, char** argv);
/// `depthmot-bench model`: whole networks, forward or forward+backward, with peak memory
/// (apps/bench/model.cpp).
int bench_model(int argc, char** argv);
/// `depthmot-bench ops`: elementwise, activation and reduction kernels (apps/bench/ops.cpp).
int bench_ops(int argc, char** argv);
/// `depthmot-bench loader`: batch build time and consumer wait of the training DataLoader
/// (apps/bench/loader.cpp).
int bench_loader(int argc, char** argv);
/// `depthmot-bench tracker`: association time per frame of the trackers (apps/bench/tracker.cpp).
int bench_tracker(int argc, char** argv);

}  // namespace depthmot::bench
