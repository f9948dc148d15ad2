#include "fixtures.h"

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <iterator>

#include <fstream>

#include <sys/stat.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "core/io/safetensors.h"

#ifndef DEPTHMOT_FIXTURE_DIR
#error "DEPTHMOT_FIXTURE_DIR must be defined for the test target"
#endif

namespace depthmot::testing {
using namespace core;

namespace {

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string case_of(const std::string& key) {
  return key.substr(0, key.find('.'));
}

std::string index_str(int64_t flat, const Shape& sizes) {
  std::vector<int64_t> idx(sizes.size());
  for (size_t d = sizes.size(); d-- > 0;) {
    idx[d] = flat % sizes[d];
    flat /= sizes[d];
  }
  std::ostringstream os;
  os << '[';
  for (size_t d = 0; d < idx.size(); ++d) os << (d ? ", " : "") << idx[d];
  os << ']';
  return os.str();
}

}  // namespace

Fixture load_fixture(const std::string& name) {
  const std::string path = std::string(DEPTHMOT_FIXTURE_DIR) + "/" + name + ".safetensors";
  struct stat st;
  if (::stat(path.c_str(), &st) != 0)
    throw std::runtime_error(
        "[load_fixture] missing fixture file '" + path +
        "' (generate it with /usr/bin/python3 tools/fixtures/<script>.py from the repo root)");
  return io::load_safetensors(path);
}

Tensor fixture_tensor(const Fixture& fixture, const std::string& key) {
  auto it = fixture.find(key);
  if (it != fixture.end()) return it->second;
  std::vector<std::string> near;
  for (const auto& [k, t] : fixture)
    if (case_of(k) == case_of(key)) near.push_back(k);
  if (near.empty()) {
    std::vector<std::pair<size_t, std::string>> ranked;
    for (const auto& [k, t] : fixture) ranked.emplace_back(edit_distance(k, key), k);
    std::sort(ranked.begin(), ranked.end());
    for (size_t i = 0; i < ranked.size() && i < 8; ++i) near.push_back(ranked[i].second);
  }
  std::string message = "[fixture_tensor] no key '" + key + "' in the fixture";
  if (fixture.empty()) {
    message += ", which is empty";
  } else {
    message += "; nearby keys:";
    for (size_t i = 0; i < near.size(); ++i) message += (i ? ", " : " ") + near[i];
  }
  throw std::out_of_range(message);
}

void require_close(const Tensor& actual, const Tensor& expected, double rtol, double atol) {
  INFO("actual shape " << shape_str(actual.sizes()) << ", expected shape " << shape_str(expected.sizes()));
  REQUIRE(actual.sizes() == expected.sizes());
  const std::vector<double> a = actual.to_vector<double>();
  const std::vector<double> e = expected.to_vector<double>();
  int64_t worst = -1, failures = 0;
  double worst_excess = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    double tol = atol + rtol * std::abs(e[i]);
    double diff = std::abs(a[i] - e[i]);
    bool bad = std::isnan(a[i]) || std::isnan(e[i]) || !(diff <= tol);
    if (a[i] == e[i]) bad = false;  // equal infinities
    if (!bad) continue;
    ++failures;
    double excess = std::isnan(diff) ? INFINITY : diff - tol;
    if (worst < 0 || excess > worst_excess) {
      worst = int64_t(i);
      worst_excess = excess;
    }
  }
  std::ostringstream report;
  report.precision(17);
  if (worst >= 0) {
    size_t w = size_t(worst);
    report << failures << " of " << a.size() << " elements differ beyond atol " << atol << " + rtol " << rtol
           << " * |expected|; worst at " << index_str(worst, actual.sizes()) << ": actual " << a[w]
           << ", expected " << e[w] << ", |diff| " << std::abs(a[w] - e[w]) << ", tolerance "
           << atol + rtol * std::abs(e[w]);
  }
  INFO(report.str());
  REQUIRE(failures == 0);
}

void require_rel_close(const core::Tensor& a, const core::Tensor& b, double rel, double atol) {
  REQUIRE(a.sizes() == b.sizes());
  std::vector<double> av = a.to_vector<double>(), bv = b.to_vector<double>();
  double diff = 0, scale = 0;
  for (size_t i = 0; i < av.size(); ++i) {
    diff = std::max(diff, std::abs(av[i] - bv[i]));
    scale = std::max(scale, std::abs(bv[i]));
  }
  INFO("max |a - b| = " << diff << ", max |b| = " << scale);
  REQUIRE(diff <= rel * scale + atol);
}

TempDir::TempDir(const std::string& tag) {
  path = std::filesystem::temp_directory_path() / ("depthmot_" + tag + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(path);
  std::filesystem::create_directories(path);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path, ec);
}

std::string TempDir::file(const std::string& name) const {
  return (path / name).string();
}

std::string TempDir::write(const std::string& name, const std::string& text) const {
  const std::filesystem::path p = path / name;
  std::filesystem::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
  return p.string();
}

ToolRun run_tool(const std::string& tool, const std::vector<std::string>& args,
                 const ToolRunOptions& options) {
  const TempDir dir("tool");
  const std::string out_path = dir.file("out"), err_path = dir.file("err");
  const std::string tool_path = std::string(DEPTHMOT_BIN_DIR) + "/" + tool;
  const std::string exe = options.launcher.empty() ? tool_path : options.launcher[0];
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(exe.c_str()));
  for (size_t i = 1; i < options.launcher.size(); ++i)
    argv.push_back(const_cast<char*>(options.launcher[i].c_str()));
  if (!options.launcher.empty()) argv.push_back(const_cast<char*>(tool_path.c_str()));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("run_tool: fork failed");
  if (pid == 0) {
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0) ::_exit(126);
    ::dup2(in, 0);
    ::dup2(out, 1);
    ::dup2(err, 2);
    if (options.file_size_limit > 0) {
      ::signal(SIGXFSZ, SIG_IGN);  // kept across exec
      const rlimit limit{rlim_t(options.file_size_limit), rlim_t(options.file_size_limit)};
      if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
    }
    for (const auto& [key, value] : options.env) ::setenv(key.c_str(), value.c_str(), 1);
    ::execv(exe.c_str(), argv.data());
    ::_exit(127);
  }
  ToolRun r;
  const auto start = std::chrono::steady_clock::now();
  auto elapsed_ms = [&] {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  };
  int status = 0;
  bool sent = false;
  if (options.kill_after_ms >= 0 || options.kill_when) {
    double kill_at = options.kill_after_ms >= 0 ? options.kill_after_ms : INFINITY;
    for (pid_t w = 0; (w = ::waitpid(pid, &status, WNOHANG)) == 0 || (w < 0 && errno == EINTR);) {
      if (w == 0 && options.kill_when && kill_at == INFINITY && options.kill_when())
        kill_at = elapsed_ms() + options.kill_delay_ms;
      if (w == 0 && elapsed_ms() >= kill_at) {
        sent = ::kill(pid, SIGKILL) == 0;
        while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
        }
        break;
      }
      ::usleep(500);
    }
  } else {
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  }
  r.ms = elapsed_ms();
  r.killed = sent && WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  auto slurp = [](const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  };
  r.out = slurp(out_path);
  r.err = slurp(err_path);
  return r;
}

void module_to_float64(nn::Module& m) {
  for (const auto& [name, t] : m.state_dict()) {
    if (t.dtype() != core::DType::Float32) continue;
    const core::Tensor c = t.detach().to(core::DType::Float64).contiguous();
    core::TensorImpl* impl = t.impl();
    impl->storage = c.storage();
    impl->strides = c.strides();
    impl->offset = c.offset();
    impl->dtype = core::DType::Float64;
  }
}

}  // namespace depthmot::testing
