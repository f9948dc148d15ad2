#pragma once
// Readers of the on-disk layouts DepthMOT trains on, producing a DatasetIndex (train/dataset.h). No image is
// decoded: a reader lists the image files and parses the annotation text.
//
// VisDrone2019-MOT (`visdrone`): ROOT/sequences/<seq>/<digits>.<ext> and ROOT/annotations/<seq>.txt with
//   `frame,id,left,top,w,h,score,category,truncation,occlusion` (10 columns; the file is sorted by id then
//   frame, rows are grouped by frame here). Category 0 (ignored region) and 11 (others) rows and rows with
//   score 0 go to FrameRecord::ignore; the rest to boxes. With `visdrone_evaluated_only` the boxes keep only
//   the five evaluated categories {1, 4, 5, 6, 9} (the other categories are dropped, not ignored).
// UAVDT (`uavdt`): ROOT/UAV-benchmark-M/<seq>/img<digits>.jpg, ground truth GT/<seq>_gt_whole.txt
//   `frame,id,left,top,w,h,out_of_view,occlusion,category` (category 1 car, 2 truck, 3 bus; out_of_view is
//   stored in Annotation::truncation) and the optional GT/<seq>_gt_ignore.txt (columns 1-6 read) for the
//   ignore regions. GT defaults to ROOT/UAV-benchmark-MOTD_v1.0/GT.
// MOTChallenge (`mot`): ROOT/<seq>/{seqinfo.ini, <imDir>/, gt/gt.txt} with
//   `frame,id,x,y,w,h,conf,class,visibility`; conf 0 rows go to ignore, as do rows whose class is not in
//   `mot_classes` (when given) or whose visibility is below `mot_min_visibility`. frameRate, imWidth,
//   imHeight come from seqinfo.ini. A negative visibility (MOT15's -1 world coordinates) counts as unknown
//   (never below mot_min_visibility, visibility_pct -1). MOT15 rows (10 columns: frame,id,x,y,w,h,conf,X,Y,Z
//   with world coordinates, TUD / PETS as distributed) have no class or visibility: class 1, visibility
//   unknown. A sequence folder with seqinfo.ini but no <imDir>/ is read from its video
//   (core::io::find_sequence_video: <name>.avi / .mp4 / ...): frames 1..seqLength, FrameRecord::video_frame
//   set, the pixels decoded by verify_images into train/video_frames.h's cache.
//
// Common rules. Image files: extensions .jpg .jpeg .png .bmp (any case); the frame number is the last run of
// digits of the file name ("img000012.jpg" -> 12); two files with one frame number are an error. Annotation
// text: comma-separated numbers, blank lines skipped, '\r' tolerated; boxes tlwh in pixels; frames 1-based.
// A frame with an image and no row is kept with no boxes. Errors (std::runtime_error): a missing root,
// folder or annotation file ("path: reason"), a malformed row ("path:line: reason": non-numeric field, too
// few columns, w or h <= 0, frame < 1, frame without an image file (beyond the last image or in a gap)) and
// a sequence without images. With `skip_bad` a bad row, a missing annotation file or an empty sequence is
// skipped and counted in DatasetIndex::report instead (the first `max_messages` texts are kept); a missing
// root folder always throws.
#include <array>
#include <map>
#include <string>
#include <vector>

#include "core/frame_range.h"
#include "train/dataset.h"

namespace depthmot::train {

struct DatasetOptions {
  bool skip_bad = false;               // count bad rows / files in the report instead of throwing
  size_t max_messages = 10;            // LoadReport::messages kept
  std::vector<std::string> sequences;  // only these sequences, in this order (all, sorted by name, if empty)
  // VisDrone.
  bool visdrone_evaluated_only = false;  // keep only categories {1, 4, 5, 6, 9} in boxes
  // UAVDT.
  std::string uavdt_gt_dir;         // empty: ROOT/UAV-benchmark-MOTD_v1.0/GT
  std::string uavdt_split = "all";  // see uavdt_split()
  // MOTChallenge.
  std::vector<int> mot_classes;  // classes kept in boxes (all when empty); others go to ignore
  float mot_min_visibility = 0;  // rows below go to ignore
};

/// FairMOT's identity numbering for the ID loss (gen_labels_*.py: one running counter over the sequences):
/// every (sequence, track id) pair gets an id 0, 1, ... in sequence order and, within a sequence, in
/// ascending track-id order; boxes without an identity keep -1 (ignore regions are left as they are).
/// Returns the number of identities (the classifier's nID).
int64_t assign_global_ids(DatasetIndex& index);

/// The five classes the VisDrone toolkit evaluates: pedestrian 1, car 4, van 5, truck 6, bus 9.
const std::vector<int>& visdrone_evaluated_classes();

/// UAVDT sequence lists by name: "official-train" / "official-test" (the 30 / 20 split of M_attr),
/// "depthmot-train" / "depthmot-test" (DepthMOT's 40 / 10 split of gen_labels_uavdt.py), or "all" (the 50
/// sequences M0101..M1401). Throws std::invalid_argument for another name.
std::vector<std::string> uavdt_split(const std::string& name);

/// Image files of one folder by frame number (ascending): pairs (frame, path). Throws std::runtime_error
/// when the folder is missing or two files share a frame number.
std::vector<std::pair<int, std::string>> list_frame_images(const std::string& dir);

DatasetIndex load_visdrone(const std::string& root, const DatasetOptions& options = {});
DatasetIndex load_uavdt(const std::string& root, const DatasetOptions& options = {});
DatasetIndex load_mot(const std::string& root, const DatasetOptions& options = {});
/// Reads the header of every frame's image (train::image_size: no pixel decoding for JPEG / PNG / BMP) and
/// records the sequence size when all its frames agree. A missing or unreadable image throws
/// std::runtime_error naming the file, or with options.skip_bad drops the frame and counts it in
/// index.report.skipped_frames (a sequence left without frames is dropped and counted too). Run it once
/// before training so that a bad file stops the job at the start, not hours in.
void verify_images(DatasetIndex& index, const DatasetOptions& options = {});

/// Keeps the frames of every sequence inside its range (ranges.of(name)), before verify_images so that only
/// those frames are read. Throws std::runtime_error "SEQ: no frame in --frames RANGE (its frames are F-L)"
/// for a sequence left without frames.
void keep_frames(DatasetIndex& index, const core::SequenceFrameRanges& ranges);

/// Dispatch by layout name: "visdrone", "uavdt" or "mot" (std::invalid_argument otherwise).
DatasetIndex load_dataset(const std::string& layout, const std::string& root,
                          const DatasetOptions& options = {});

}  // namespace depthmot::train
