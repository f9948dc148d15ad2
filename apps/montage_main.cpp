// depthmot-montage: images side by side with labels (apps/pipeline/render.h side_by_side), e.g. two
// trackers' renderings of one frame for docs/real-data.md.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/cli/cli.h"
#include "apps/pipeline/render.h"
#include "core/io/atomic_file.h"
#include "core/io/image_header.h"

int main(int argc, char** argv) {
  using namespace depthmot;
  std::vector<std::string> images, labels;
  std::string out;
  double scale = 1;
  cli::Parser p("depthmot-montage", "--out OUT.jpg IMAGE... [--labels A,B,...]",
                "Puts images side by side (scaled to the first one's height), each under its label, and "
                "writes the result as a JPEG or PNG (by OUT's extension).");
  p.positional("IMAGE", images, "the images, left to right").must_exist(cli::PathKind::kFile).required();
  p.option("--labels", labels, "LIST", "one label per image, comma-separated").no_default();
  p.option("--scale", scale, "S", "scale of the result").range(0.05, 4);
  p.option("--out", out, "FILE", "the picture (.jpg or .png)").writes().required();
  return cli::run(argc, argv, p, [&] {
    std::vector<cv::Mat> mats;
    for (const std::string& path : images)
      mats.push_back(
          core::io::decode_image(path, [](const std::string& f) { return cv::imread(f, cv::IMREAD_COLOR); }));
    cv::Mat m = pipeline::side_by_side(mats, labels);
    if (scale != 1) cv::resize(m, m, cv::Size(), scale, scale, cv::INTER_AREA);
    const std::string ext = out.size() >= 4 ? out.substr(out.size() - 4) : "";
    std::vector<uint8_t> bytes;
    if (!cv::imencode(ext == ".png" || ext == ".PNG" ? ".png" : ".jpg", m, bytes,
                      {cv::IMWRITE_JPEG_QUALITY, 90}))
      throw std::runtime_error(out + ": cannot encode the picture");
    core::io::write_file_atomic(out, std::string(bytes.begin(), bytes.end()));
    return cli::kExitOk;
  });
}
