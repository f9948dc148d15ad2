#pragma once
// The FairMOT / JDE training layout (`jde`): image lists plus one label file per image, as written by
// FairMOT's and DepthMOT's gen_labels_*.py and read by JointDataset (src/lib/datasets/dataset/jde.py).
//
// Data config JSON: {"root": "<dir>", "train": {"<name>": "<list file>", ...}, "test": {...}, ...}; the list
//   paths (and a relative root) are relative to a base folder (FairMOT: its src/ folder, the working
//   directory of train.py). Other keys and values of other types are ignored; inside the chosen split every
//   value must be a string.
// List file: one image path per line, relative to root (an absolute path is used as is); blank lines
//   skipped, surrounding whitespace and '\r' stripped.
// Label file: the image path with its last `images` path component replaced by `labels_with_ids` and its
//   extension by `.txt` (FairMOT replaces every "images" substring and only .png / .jpg); one line per box
//   `class id cx cy w h`, centre and size normalised by the image width and height; id -1 = no identity;
//   a missing label file = an image without objects; blank lines skipped.
// Output: a DatasetIndex with layout "jde". Boxes are tlwh in pixels, x = (cx - w / 2) * W, y = (cy - h / 2)
//   * H, w * W, h * H (W x H = the image size from its header), cls = the label's class, id = the label's
//   id as in the file (FairMOT's per-dataset id offsets are not applied). Sequences: images grouped by
//   their parent folder (sequence name = the folder name, dir = its path), in order of first appearance;
//   within one, frames are ordered by the last run of digits of the file name (frame = that number, so
//   names from 000000 give a frame 0) when every file has one and they are distinct, else kept in list
//   order with frame = 1, 2, ...; the sequence size is set when all its images have one size (else 0);
//   frame_rate stays 30.
// Errors (std::runtime_error): a missing JSON / list file / image ("path: reason"), bad JSON
//   ("path:line:column: reason"), a missing split or root key ("path: reason"), a malformed label line
//   ("path:line: reason": not 6 numbers, non-integer class or id, id < -1, w or h < 0, non-finite values).
//   With `skip_bad`, a bad label line is skipped (LoadReport::skipped_rows), a missing or unreadable image
//   drops the frame (skipped_frames); missing JSON / list files, JSON errors and an image path without an
//   `images` folder always throw.
#include <string>
#include <utility>
#include <vector>

#include "core/io/image_header.h"
#include "train/dataset.h"

namespace depthmot::train {

struct JdeOptions {
  std::string split = "train";  // key of the data config ("train", "test", "test_emb", ...)
  bool skip_bad = false;        // count bad label lines / missing images in the report instead of throwing
  size_t max_messages = 10;     // LoadReport::messages kept
};

/// The data config: root and, per split key, the (name, list path) pairs in file order, paths as written.
struct JdeConfig {
  std::string root;
  std::vector<std::pair<std::string, std::vector<std::pair<std::string, std::string>>>> splits;
};

/// Parses a data config JSON file (see above). Errors: missing file, bad JSON ("path:line:column: ..."),
/// no string "root", a split value that is not an object of strings.
JdeConfig read_jde_config(const std::string& json_path);

/// Reads every list of `options.split` in the config. base_dir: the folder the list paths and a relative
/// root are resolved against (empty = the JSON file's folder). Throws when the split key is absent.
DatasetIndex read_jde(const std::string& json_path, const std::string& base_dir = "",
                      const JdeOptions& options = {});

/// Reads one list file with image paths relative to `root` (options.split is unused).
DatasetIndex read_jde_list(const std::string& list_path, const std::string& root,
                           const JdeOptions& options = {});

/// The label file of an image (see above). Throws std::runtime_error when the path has no `images` folder.
std::string jde_label_path(const std::string& image_path);

/// Image width and height in pixels, and the header reader (core/io/image_header.h).
using core::io::ImageSize;
using core::io::read_image_header;

/// read_image_header. Throws std::runtime_error ("path: ...") for a missing image, and the errors of
/// core::io::check_image_size for any other file (a JPEG / PNG / BMP header without a valid size, any other
/// format, a size above the limits).
ImageSize image_size(const std::string& path);

}  // namespace depthmot::train
