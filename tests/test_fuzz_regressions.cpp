// Regression tests of the findings of the libFuzzer targets (tests/fuzz, docs/reliability.md "Fuzzing"):
// each case holds the input that crashed a reader (reduced to its essence where it was long) and checks that
// the reader now rejects it with a clear error naming the file and line.
#include <catch2/catch.hpp>

#include <string>

#include "fixtures.h"
#include "tracker/eval/seqinfo.h"

using namespace depthmot;
using Catch::Matchers::Contains;
using depthmot::testing::TempDir;

TEST_CASE("fuzz finding: seqinfo.ini integers beyond INT_MAX are refused, not cast", "[fuzz]") {
  // fuzz_seqinfo: imWidth=1900999999999999999999 was converted to int (undefined behaviour, UBSan
  // float-cast-overflow in read_seqinfo).
  TempDir d("fuzz_seqinfo");
  const std::string p =
      d.write("seqinfo.ini", "\xEF\xBB\xBF[SequencE]\r\nimWidth=1900999999999999999999\r\nimWidth=1920\r\n");
  CHECK_THROWS_WITH(tracker::eval::read_seqinfo(p),
                    Contains(p + ":2: imWidth: expected a non-negative integer up to 2147483647") &&
                        Contains("1900999999999999999999"));
  for (const char* key : {"seqLength", "imHeight"})
    CHECK_THROWS_WITH(
        tracker::eval::read_seqinfo(d.write("s.ini", std::string("[Sequence]\n") + key + "=2147483648\n")),
        Contains(":2: " + std::string(key) + ": expected a non-negative integer up to 2147483647"));
  const tracker::eval::SequenceInfo ok =
      tracker::eval::read_seqinfo(d.write("ok.ini", "[Sequence]\nseqLength=2147483647\n"));
  CHECK(ok.seq_length == 2147483647);
}
