// `ensemble take info|export|verify|recover`: inspect and repair recorded takes.
#include <iostream>
#include <memory>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/commands.h"
#include "core/take.h"

namespace ensemble::apps {

namespace {

int Fail(const std::string& command, const Status& status) {
  std::cerr << "ensemble take " << command << ": " << status.message() << "\n";
  return status.code() == StatusCode::kNotFound || status.code() == StatusCode::kInvalidArgument
             ? kExitUsage
             : kExitFailure;
}

int Info(const std::string& dir, bool json) {
  const auto manifest = ReadTakeManifest(dir);
  if (!manifest.ok()) return Fail("info", manifest.status());
  // A frame set is complete when every camera has the frame.
  std::int64_t incomplete = 0;
  std::vector<bool> missing_any(static_cast<std::size_t>(manifest->frame_count), false);
  for (const auto& c : manifest->cameras) {
    for (auto f : c.missing) {
      if (f >= 0 && f < manifest->frame_count) missing_any[f] = true;
    }
  }
  for (bool m : missing_any) incomplete += m;
  const std::int64_t complete = manifest->frame_count - incomplete;
  if (json) {
    nlohmann::json cameras = nlohmann::json::array();
    for (const auto& c : manifest->cameras) {
      cameras.push_back({{"id", c.id.value()},
                         {"width", c.width_px},
                         {"height", c.height_px},
                         {"pixel_format", std::string(PixelFormatName(c.pixel_format))},
                         {"frames", c.frames},
                         {"missing", c.missing}});
    }
    std::cout << nlohmann::json{{"dir", dir},
                                {"studio", manifest->studio_name},
                                {"source", manifest->source},
                                {"fps", manifest->fps},
                                {"frame_count", manifest->frame_count},
                                {"finalized", manifest->finalized},
                                {"recovered", manifest->recovered},
                                {"cameras", cameras},
                                {"frame_sets",
                                 {{"complete", complete}, {"incomplete", incomplete}}},
                                {"extra", manifest->extra}}
                     .dump(2)
              << "\n";
    return kExitOk;
  }
  std::cout << dir << ": " << manifest->frame_count << " frames at " << manifest->fps << " Hz from "
            << manifest->cameras.size() << " cameras (" << manifest->source << ")"
            << (manifest->finalized ? "" : ", NOT finalized (run `ensemble take recover`)")
            << (manifest->recovered ? ", recovered" : "") << "\n"
            << "frame sets: " << complete << " complete, " << incomplete << " incomplete\n";
  for (const auto& c : manifest->cameras) {
    std::cout << "  " << ToString(c.id) << ": " << c.width_px << "x" << c.height_px << " "
              << PixelFormatName(c.pixel_format) << ", " << c.frames << " frames, "
              << c.missing.size() << " missing\n";
  }
  return kExitOk;
}

int Export(const std::string& dir, int camera, std::int64_t frame, const std::string& out) {
  const auto reader = TakeReader::Open(dir);
  if (!reader.ok()) return Fail("export", reader.status());
  const auto f = (*reader)->Read(CameraId(static_cast<std::uint16_t>(camera)), FrameIndex(frame));
  if (!f.ok()) return Fail("export", f.status());
  // Lossless: the recorded bytes as they are (Bayer stays a one-channel mosaic), RGB as RGB.
  cv::Mat mat = f->image.AsMat();
  if (f->image.format() == PixelFormat::kRGB8) cv::cvtColor(mat, mat, cv::COLOR_RGB2BGR);
  if (!cv::imwrite(out, mat))
    return Fail("export", IoError("cannot write '" + out + "' (use a .png path)"));
  std::cout << "wrote " << out << " (" << f->image.width_px() << "x" << f->image.height_px() << " "
            << PixelFormatName(f->image.format()) << ")\n";
  return kExitOk;
}

int Scan(const std::string& dir, bool repair) {
  const auto report = repair ? RecoverTake(dir) : VerifyTake(dir);
  if (!report.ok()) return Fail(repair ? "recover" : "verify", report.status());
  for (const auto& p : report->problems) std::cout << "  " << p << "\n";
  std::cout << dir << ": " << report->records << " records, " << report->bad_records << " damaged, "
            << report->torn_bytes << " bytes of incomplete records" << (repair ? " removed" : "")
            << "\n";
  if (repair) return kExitOk;
  return report->bad_records == 0 && report->torn_bytes == 0 ? kExitOk : kExitFailure;
}

}  // namespace

void RegisterTakeCommand(CLI::App& app, RunFn* run) {
  CLI::App* take = app.add_subcommand("take", "Inspect, export, verify and recover recorded takes");
  take->require_subcommand(1);
  auto dir = std::make_shared<std::string>();

  CLI::App* info =
      take->add_subcommand("info", "Cameras, frame counts, missing frames, frame sets");
  auto json = std::make_shared<bool>(false);
  info->add_option("dir", *dir, "The take directory")->required();
  info->add_flag(
      "--json", *json,
      "Print JSON (keys: cameras [{id, frames, missing}], frame_sets {complete, incomplete})");
  info->callback([run, dir, json] { *run = [dir, json] { return Info(*dir, *json); }; });

  CLI::App* exp = take->add_subcommand("export", "Write one recorded frame losslessly as PNG");
  auto camera = std::make_shared<int>(0);
  auto frame = std::make_shared<std::int64_t>(0);
  auto out = std::make_shared<std::string>();
  exp->add_option("dir", *dir, "The take directory")->required();
  exp->add_option("--camera", *camera, "Camera id")->required();
  exp->add_option("--frame", *frame, "Frame index within the take")->required();
  exp->add_option("--out", *out, "Output .png")->required();
  exp->callback([run, dir, camera, frame, out] {
    *run = [=] { return Export(*dir, *camera, *frame, *out); };
  });

  CLI::App* verify =
      take->add_subcommand("verify", "Check every frame's checksums (exit 1 on damage)");
  verify->add_option("dir", *dir, "The take directory")->required();
  verify->callback([run, dir] { *run = [dir] { return Scan(*dir, false); }; });

  CLI::App* recover = take->add_subcommand(
      "recover",
      "After a crash: cut incomplete records and rebuild take.json from the frames on disk");
  recover->add_option("dir", *dir, "The take directory")->required();
  recover->callback([run, dir] { *run = [dir] { return Scan(*dir, true); }; });
}

}  // namespace ensemble::apps
