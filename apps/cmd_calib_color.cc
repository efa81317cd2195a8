// `ensemble calib color`: per-camera colour correction to a reference camera from a take of the
// 24-patch colour chart (calib/color.h), with the CIEDE2000 difference before and after.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>

#include "apps/commands.h"
#include "calib/color.h"

namespace ensemble::apps {

namespace {

struct ColorFlags {
  std::string take;
  std::string out;
  int reference = -1;  // -1: the take's first camera
  int frame_step = 1;
  int max_frames = 0;
  std::string ccm = "3x3";
  bool require_all = false;
  bool json = false;
  int threads = 0;
};

int Fail(const Status& status, int code) {
  std::cerr << "ensemble calib color: " << status.message() << "\n";
  return code;
}

// "color.yaml" -> "color.summary.json", beside it.
std::string SummaryPath(const std::string& out) {
  std::filesystem::path p(out);
  p.replace_extension(".summary.json");
  return p.string();
}

std::string Fixed(double value, int decimals) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  return text;
}

void PrintTable(const calib::ColorCalibResult& r) {
  std::printf("colour correction to %s, take %s\n", ToString(r.corrections.reference).c_str(),
              r.take_dir.c_str());
  std::printf("%-7s %12s %8s %7s   %s\n", "camera", "frames used", "patches", "gamma",
              "ΔE00 mean before -> after   (max before -> after, worst patch)");
  for (const calib::CameraColorReport& c : r.cameras) {
    const std::string frames = std::to_string(c.measurement.frames_used.size()) + "/" +
                               std::to_string(c.measurement.frames_read);
    if (!c.status.ok()) {
      std::printf("%-7s %12s %8s %7s   no correction (see below)\n", ToString(c.camera).c_str(),
                  frames.c_str(), "-", "-");
      continue;
    }
    const calib::CameraColorCorrection* k = r.corrections.Find(c.camera);
    const std::string gamma = k ? Fixed(k->source_gamma, 2) : "-";
    if (c.camera == r.corrections.reference) {
      std::printf("%-7s %12s %8d %7s   the reference\n", ToString(c.camera).c_str(), frames.c_str(),
                  c.patches_measured, gamma.c_str());
      continue;
    }
    std::printf(
        "%-7s %12s %8s %7s   %5.2f -> %4.2f   (%5.2f -> %4.2f, %s)\n", ToString(c.camera).c_str(),
        frames.c_str(),
        (std::to_string(c.patches_fitted) + "/" + std::to_string(c.patches_measured)).c_str(),
        gamma.c_str(), c.before.mean_de00, c.after.mean_de00, c.before.max_de00, c.after.max_de00,
        std::string(calib::ChartPatchName(c.after.worst_patch)).c_str());
  }
}

int RunColor(const ColorFlags& flags) {
  namespace fs = std::filesystem;
  if (!fs::exists(fs::path(flags.take) / "take.json")) {
    return Fail(NotFound("'" + flags.take +
                         "' is not a take (no take.json); record one with the chart, e.g. "
                         "`ensemble sim render --scenario colorchart --color-variation --out DIR`"),
                kExitUsage);
  }
  calib::ColorCalibOptions options;
  if (flags.reference >= 0)
    options.reference = CameraId(static_cast<std::uint16_t>(flags.reference));
  options.frame_step = flags.frame_step;
  options.max_frames = flags.max_frames;
  options.require_every_camera = flags.require_all;
  options.threads = flags.threads;
  options.fit.shape = *calib::CcmShapeFromName(flags.ccm);  // CLI11 checked the name
  if (Status s = options.Validate(); !s.ok()) return Fail(s, kExitUsage);

  const auto result = calib::CalibrateColorFromTake(
      flags.take, options,
      [](const std::string& line) { std::cerr << "calib color: " << line << "\n"; });
  if (!result.ok()) {
    return Fail(result.status(),
                result.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure);
  }
  if (Status s = calib::WriteColorCorrection(result->corrections, flags.out); !s.ok())
    return Fail(s, kExitFailure);
  const std::string summary_path = SummaryPath(flags.out);
  const nlohmann::json summary = result->ToJson();
  {
    std::ofstream file(summary_path);
    file << summary.dump(2) << "\n";
    if (!file)
      return Fail(IoError("cannot write the summary '" + summary_path + "'"), kExitFailure);
  }

  int missing = 0;
  for (const auto& c : result->cameras) missing += c.status.ok() ? 0 : 1;
  if (flags.json) {
    std::cout << summary.dump(2) << "\n";
  } else {
    PrintTable(*result);
    const std::size_t corrected = result->corrections.cameras.size();
    std::printf("mean ΔE00 of the %zu corrected cameras to %s: %.2f -> %.2f (%.1f s)\n",
                corrected > 0 ? corrected - 1 : 0, ToString(result->corrections.reference).c_str(),
                result->MeanBefore(), result->MeanAfter(), result->seconds);
    std::printf("wrote %s (%zu cameras) and %s\n", flags.out.c_str(), corrected,
                summary_path.c_str());
  }
  if (missing > 0) {
    std::cerr << "ensemble calib color: " << missing << " of " << result->cameras.size()
              << " cameras have no colour correction:\n";
    for (const auto& c : result->cameras) {
      if (!c.status.ok()) std::cerr << "  " << c.status.message() << "\n";
    }
  }
  return kExitOk;
}

}  // namespace

void RegisterCalibColorCommand(CLI::App& calib, RunFn* run) {
  auto flags = std::make_shared<ColorFlags>();
  CLI::App* color = calib.add_subcommand(
      "color",
      "Correct every camera's colours to a reference camera from a take of the 24-patch chart");
  color
      ->add_option("--take", flags->take,
                   "A take in which the 24-patch colour chart (ColorChecker layout, on a dark "
                   "card) is moved in front of the cameras")
      ->required();
  color
      ->add_option("--out", flags->out,
                   "The corrections (OpenCV YAML: per camera source_gamma, reference_gamma and a "
                   "3x3 or 4x3 ccm); a summary is written beside it as <name>.summary.json")
      ->required();
  color
      ->add_option("--reference", flags->reference,
                   "Camera id every other camera is corrected to (default: the take's first "
                   "camera)")
      ->check(CLI::Range(0, 65535));
  color->add_option("--frame-step", flags->frame_step, "Read every n-th frame")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  color
      ->add_option("--max-frames", flags->max_frames,
                   "Frames read per camera, spread evenly over the take (0: all)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  color
      ->add_option("--ccm", flags->ccm,
                   "3x3 (gains and crosstalk in linear light) or 4x3 (also an offset per "
                   "channel, for cameras with a residual black level)")
      ->check(CLI::IsMember({"3x3", "4x3"}))
      ->capture_default_str();
  color->add_flag("--require-all", flags->require_all,
                  "Fail (exit 1, nothing written) when any camera never saw the chart; by "
                  "default those cameras are listed and left without a correction");
  color->add_flag("--json", flags->json,
                  "Print the summary as JSON (keys: reference_camera, delta_e00_mean_before, "
                  "delta_e00_mean_after, cameras [{id, ok, error, frames_used, patches_fitted, "
                  "delta_e00 {before, after: {mean, max, worst_patch}}}])");
  color->add_option("--threads", flags->threads, "Cameras measured in parallel (0: one per core)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  color->footer(
      "The chart is found with OpenCV's mcc detector and its patches re-registered on the card; "
      "frames where it is small, more than 60 degrees oblique or misregistered are skipped, and "
      "each patch's colour is the median over the frames kept. Each camera's response gamma is "
      "fitted to the six neutral patches, and a colour correction matrix (cv::ccm, CIEDE2000 "
      "loss) maps its linear colours onto the reference camera's. Differences are CIEDE2000 "
      "over the 24 patches, both cameras read as sRGB.\n"
      "Example: ensemble sim render --scenario colorchart --color-variation --out /tmp/cc && "
      "ensemble calib color --take /tmp/cc --out /tmp/cc/color.yaml");
  color->callback([run, flags] { *run = [flags] { return RunColor(*flags); }; });
}

}  // namespace ensemble::apps
