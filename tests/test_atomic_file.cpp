#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "core/io/atomic_file.h"
#include "core/io/json.h"
#include "tests/fixtures.h"

namespace fs = std::filesystem;
using depthmot::core::io::AtomicFile;
using depthmot::core::io::write_file_atomic;
using depthmot::testing::TempDir;

namespace {

std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

size_t entries(const fs::path& dir) {
  return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

}  // namespace

TEST_CASE("AtomicFile: the target appears only on commit, whole", "[io][atomic]") {
  TempDir d("atomic");
  const std::string path = d.file("sub/dir/out.txt");
  {
    AtomicFile f(path);
    CHECK(fs::exists(f.temp_path()));
    CHECK(fs::path(f.temp_path()).parent_path() == fs::path(path).parent_path());
    CHECK(fs::path(f.temp_path()).extension() == ".txt");
    f.write("hello ");
    f.write(std::string(100000, 'x'));
    CHECK_FALSE(fs::exists(path));
    f.commit();
    CHECK_FALSE(fs::exists(f.temp_path()));
  }
  CHECK(read_all(path) == "hello " + std::string(100000, 'x'));
  CHECK(entries(fs::path(path).parent_path()) == 1);
}

TEST_CASE("AtomicFile: an abandoned or failed write leaves the old file and no temporary", "[io][atomic]") {
  TempDir d("atomic_old");
  const std::string path = d.write("keep.txt", "old");
  {
    AtomicFile f(path);
    f.write("new but abandoned");
  }
  CHECK(read_all(path) == "old");
  CHECK(entries(d.path) == 1);
  {
    AtomicFile f(path);
    f.write("x");
    f.discard();
    f.discard();  // idempotent
    CHECK_THROWS_AS(f.commit(), std::logic_error);
  }
  CHECK(read_all(path) == "old");
  // A folder as the target is refused up front (not found out at the rename, after all the work), and
  // renaming onto a folder that appeared meanwhile fails naming the target, the temporary removed.
  fs::create_directory(d.path / "folder");
  fs::create_directory(d.path / "folder" / "inner");
  CHECK_THROWS_WITH(AtomicFile(d.file("folder")),
                    d.file("folder") + ": is a directory, expected a file path");
  AtomicFile f(d.file("later"));
  fs::create_directory(d.path / "later");
  fs::create_directory(d.path / "later" / "inner");
  f.write("x");
  CHECK_THROWS_WITH(f.commit(), Catch::StartsWith(d.file("later") + ": cannot write file ("));
  CHECK(entries(d.path) == 3);
  write_file_atomic(path, "replaced");
  CHECK(read_all(path) == "replaced");
}

TEST_CASE("AtomicFile: parents on request, and a name-only temporary for writers that open it",
          "[io][atomic]") {
  TempDir d("atomic_opts");
  const std::string nested = d.file("missing/out.bin");
  CHECK_THROWS_WITH(AtomicFile(nested, {.create_parents = false}),
                    nested + ": cannot create temporary file (No such file or directory)");
  CHECK_FALSE(fs::exists(d.path / "missing"));

  const std::string video = d.file("v.mp4");
  AtomicFile f(video, {.create_parents = true, .open = false});
  CHECK(fs::path(f.temp_path()).extension() == ".mp4");
  CHECK_THROWS_AS(f.write("x"), std::logic_error);
  {
    std::ofstream other(f.temp_path(), std::ios::binary);
    other << "frames";
  }
  f.commit();
  CHECK(read_all(video) == "frames");
  // A target that is a folder is refused up front (not found out at the rename, after all the work).
  fs::create_directories(d.path / "dir.txt");
  CHECK_THROWS_WITH(AtomicFile(d.file("dir.txt")),
                    d.file("dir.txt") + ": is a directory, expected a file path");
}

TEST_CASE("json_escape / json_quote escape quotes, backslashes and control characters only", "[io][json]") {
  using depthmot::core::io::json_escape;
  CHECK(json_escape("a\"b\\c") == "a\\\"b\\\\c");
  CHECK(json_escape(std::string("\n\t\x01\x1f", 4)) == "\\u000a\\u0009\\u0001\\u001f");
  CHECK(json_escape("caf\xc3\xa9 /") == "caf\xc3\xa9 /");
  CHECK(depthmot::core::io::json_quote("x") == "\"x\"");
  // What it writes parses back to the original.
  const std::string s = "q\"\\\n\x02 \xc3\xa9";
  CHECK(depthmot::core::io::parse_json(depthmot::core::io::json_quote(s)).text == s);
}
