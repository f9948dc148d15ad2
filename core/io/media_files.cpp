#include "core/io/media_files.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <stdexcept>
#include <vector>

namespace depthmot::core::io {

namespace fs = std::filesystem;

bool is_video_file(const std::string& path) {
  static const char* kExt[] = {".mp4", ".avi", ".mkv", ".mov", ".mpg", ".mpeg", ".webm", ".m4v", ".wmv"};
  std::string e = fs::path(path).extension().string();
  for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
  return std::any_of(std::begin(kExt), std::end(kExt), [&](const char* k) { return e == k; });
}

std::string find_sequence_video(const std::string& dir, const std::string& name, const std::string& im_dir) {
  std::error_code ec;
  std::vector<fs::path> videos;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec) && is_video_file(it->path().string())) videos.push_back(it->path());
  std::sort(videos.begin(), videos.end());
  const auto named =
      std::find_if(videos.begin(), videos.end(), [&](const fs::path& v) { return v.stem() == name; });
  if (named != videos.end()) return named->string();
  if (videos.size() == 1) return videos[0].string();
  throw std::runtime_error(dir + ": has seqinfo.ini but no image folder '" + im_dir + "' and " +
                           (videos.empty() ? "no video file" : "several video files"));
}

}  // namespace depthmot::core::io
