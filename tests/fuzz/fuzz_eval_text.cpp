// libFuzzer target: depthmot-eval's MOTChallenge text readers (tracker/eval/readers.h): the input as a
// ground-truth file and as a tracker result file (with and without the MOT class / duplicate checks), then,
// when it reads, grouped by frame and turned into the metrics' sequence data.
#include <algorithm>
#include <string>

#include "tests/fuzz/fuzz_common.h"
#include "tracker/eval/readers.h"

using namespace depthmot;
namespace ev = tracker::eval;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = fuzz::write_scratch("gt.txt", data, size);
  fuzz::expect_errors([&] { (void)ev::read_results(path, true, true); });
  fuzz::expect_errors([&] {
    const ev::EvalFile gt = ev::read_mot_gt(path);
    const ev::EvalFile res = ev::read_results(path, false, false);
    const int length = ev::resolve_seq_length(0, "", gt, res);
    // Per-frame storage is allocated up to the sequence length (kMaxEvalFrame at most, bounded by the
    // reader); stay at lengths a short input can use so that every execution is fast.
    if (length > 2000) return;
    ev::EvalSequence seq;
    seq.name = "fuzz";
    seq.seq_length = length;
    seq.gt_path = seq.res_path = path;
    seq.gt = ev::group_by_frame(gt, length);
    seq.res = ev::group_by_frame(res, length);
    (void)ev::build_sequence_data(seq);
  });
  return 0;
}
