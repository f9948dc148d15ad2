#pragma once
// depthmot-bench subcommands (one source file each).

#include <string>
#include <vector>

namespace depthmot::apps {

/// Milliseconds on the steady clock.
double now_ms();
/// Median of v (the mean of the two middle values for an even count).
double median(std::vector<double> v);
/// Writes `text` to `path` through a temporary file in the same directory, fsync and rename.
bool write_file_atomically(const std::string& path, const std::string& text);

/// `depthmot-bench layers`: the conv / deconv / DCN layers of DLA-34 and ResNet-18 (apps/bench_main.cpp).
int bench_layers(int argc, char** argv);
/// `depthmot-bench model`: whole networks, forward or forward+backward, with peak memory
/// (apps/bench_model.cpp).
int bench_model(int argc, char** argv);
/// `depthmot-bench ops`: elementwise, activation and reduction kernels (apps/bench_ops.cpp).
int bench_ops(int argc, char** argv);

}  // namespace depthmot::apps
