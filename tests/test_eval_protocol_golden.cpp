// depthmot-eval end to end against values produced by the official TrackEval on the committed synthetic
// cases of tests/fixtures/eval_protocols (tools/eval_protocol_golden.py): a MOTChallenge layout with and
// without --preproc, and VisDrone per class with TrackEval's class combinations.
#include <catch2/catch.hpp>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "tests/fixtures.h"
#include "tracker/eval/protocols.h"

namespace {

namespace fs = std::filesystem;

// The JSON subset both files use: nested objects whose leaves are numbers.
struct Json {
  double number = 0;
  std::map<std::string, std::shared_ptr<Json>> members;
  const Json& at(const std::string& k) const {
    const auto it = members.find(k);
    if (it == members.end()) throw std::runtime_error("missing JSON key '" + k + "'");
    return *it->second;
  }
};

struct Parser {
  const std::string& s;
  size_t i = 0;
  void ws() {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
  }
  std::string str() {
    ws();
    if (s.at(i) != '"') throw std::runtime_error("expected a string at " + std::to_string(i));
    const size_t end = s.find('"', i + 1);
    std::string out = s.substr(i + 1, end - i - 1);
    i = end + 1;
    return out;
  }
  std::shared_ptr<Json> value() {
    ws();
    auto v = std::make_shared<Json>();
    if (s.at(i) == '{') {
      ++i;
      ws();
      if (s.at(i) == '}') {
        ++i;
        return v;
      }
      for (;;) {
        const std::string k = str();
        ws();
        ++i;  // ':'
        v->members[k] = value();
        ws();
        if (s.at(i++) == '}') break;
      }
    } else {
      char* end = nullptr;
      v->number = std::strtod(s.c_str() + i, &end);
      i = static_cast<size_t>(end - s.c_str());
    }
    return v;
  }
};

std::shared_ptr<Json> load_json(const std::string& path) {
  std::ifstream f(path);
  REQUIRE(f.good());
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string text = ss.str();
  Parser p{text};
  return p.value();
}

const std::vector<std::string> kFields = {"HOTA", "DetA", "AssA", "DetRe", "DetPr",  "AssRe",  "AssPr",
                                          "LocA", "MOTA", "MOTP", "MODA",  "CLR_TP", "CLR_FN", "CLR_FP",
                                          "IDSW", "MT",   "PT",   "ML",    "Frag",   "IDF1",   "IDR",
                                          "IDP",  "IDTP", "IDFN", "IDFP"};

void require_same_fields(const Json& ours, const Json& theirs, const std::string& where) {
  for (const auto& f : kFields) {
    INFO(where << " " << f);
    CHECK(ours.at(f).number == theirs.at(f).number);
  }
}

std::shared_ptr<Json> run_cli(std::vector<std::string> args, const std::string& tag) {
  const fs::path out = fs::temp_directory_path() / ("depthmot_eval_golden_" + tag + ".json");
  args.push_back("--json");
  args.push_back(out.string());
  args.push_back("--quiet");
  const depthmot::testing::ToolRun run = depthmot::testing::run_tool("depthmot-eval", args);
  INFO(run.err);
  REQUIRE(run.exit_code == 0);
  auto j = load_json(out.string());
  fs::remove(out);
  return j;
}

const std::string kDir = std::string(DEPTHMOT_FIXTURE_DIR) + "/eval_protocols";

}  // namespace

TEST_CASE("depthmot-eval equals TrackEval on a MOTChallenge layout, with and without --preproc",
          "[eval-io][eval-golden]") {
  for (const bool preproc : {false, true}) {
    std::vector<std::string> args = {"--gt-root", kDir + "/mot_gt", "--res-root", kDir + "/mot_res"};
    if (preproc) args.push_back("--preproc");
    const auto ours = run_cli(args, preproc ? "mot_pre" : "mot");
    const auto theirs = load_json(kDir + (preproc ? "/mot_preproc_expected.json" : "/mot_expected.json"));
    REQUIRE(theirs->members.size() == 4);
    for (const auto& [seq, value] : theirs->members)
      require_same_fields(ours->at(seq), *value, (preproc ? "preproc " : "") + seq);
  }
}

TEST_CASE("depthmot-eval equals TrackEval on VisDrone per class and its class combinations",
          "[eval-io][eval-golden]") {
  const auto ours = run_cli({"--gt-root", kDir + "/visdrone", "--res-root", kDir + "/visdrone/res",
                             "--protocol", "visdrone", "--per-class"},
                            "visdrone");
  const auto theirs = load_json(kDir + "/visdrone/expected.json");
  REQUIRE(theirs->members.size() == 7);
  for (const auto& [cls, value] : theirs->members)
    require_same_fields(ours->at(cls).at("COMBINED"), *value, cls);
}
