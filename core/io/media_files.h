#pragma once
// Where a sequence's frames are on disk, as the tracker's frame sources and the training loaders both
// look for them. No decoding here (core has no OpenCV).
#include <string>

namespace depthmot::core::io {

/// True when `path`'s extension (any case) is a video container the readers open: .mp4 .avi .mkv .mov .mpg
/// .mpeg .webm .m4v .wmv.
bool is_video_file(const std::string& path);

/// The video of a MOTChallenge sequence folder that has no image folder (MOT15 as distributed here:
/// PETS09-S2L1/{PETS09-S2L1.avi, seqinfo.ini, gt/}): `dir`/<name>.<ext> when it exists, else the only video
/// file in `dir`. Throws std::runtime_error "dir: has seqinfo.ini but no image folder 'IMDIR' and no video
/// file" (or "... and several video files").
std::string find_sequence_video(const std::string& dir, const std::string& name, const std::string& im_dir);

}  // namespace depthmot::core::io
