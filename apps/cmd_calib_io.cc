// `ensemble calib export|import`: studio calibrations to and from other tools' formats (COLMAP
// text models, Middlebury `*_par.txt`); the conventions are in calib/formats.h.
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "calib/formats.h"
#include "core/calibration_io.h"

namespace ensemble::apps {

namespace {

struct ExportFlags {
  std::string in;
  std::string format;
  std::string out;
  bool drop_distortion = false;
};

struct ImportFlags {
  std::string middlebury;
  std::string out;
  int width_px = 0;
  int height_px = 0;
};

// Input the user can fix (a bad file, a refused conversion) is a usage error: nothing was written.
int Fail(const std::string& command, const Status& status) {
  std::cerr << "ensemble calib " << command << ": " << status.message() << "\n";
  switch (status.code()) {
    case StatusCode::kInvalidArgument:
    case StatusCode::kNotFound:
    case StatusCode::kFailedPrecondition: return kExitUsage;
    default: return kExitFailure;
  }
}

int RunExport(const ExportFlags& flags) {
  const auto calibration = ReadCalibration(flags.in);
  if (!calibration.ok()) return Fail("export", calibration.status());
  int distorted = 0;
  for (const Camera& camera : calibration->cameras) {
    distorted += camera.intrinsics.distortion.IsZero() ? 0 : 1;
  }
  const std::size_t n = calibration->cameras.size();
  if (flags.format == "colmap") {
    if (Status s = calib::WriteColmapText(*calibration, /*image_names=*/{}, flags.out); !s.ok()) {
      return Fail("export", s);
    }
    std::cout << "wrote COLMAP text model " << flags.out << " (cameras.txt, images.txt, "
              << "points3D.txt): " << n << " cameras, images named cam<id>.png, COLMAP ids = "
              << "camera id + 1, principal points +0.5 px for COLMAP's pixel centres\n";
    return kExitOk;
  }
  if (Status s = calib::WriteMiddleburyPar(*calibration, /*image_names=*/{}, flags.out,
                                           flags.drop_distortion);
      !s.ok()) {
    return Fail("export", s);
  }
  std::cout << "wrote Middlebury par file " << flags.out << ": " << n
            << " cameras, images named cam<id>.png\n";
  if (flags.drop_distortion && distorted > 0) {
    std::cerr << "ensemble calib export: dropped the lens distortion of " << distorted << " of "
              << n << " cameras; the file is right only for undistorted images\n";
  }
  return kExitOk;
}

int RunImport(const ImportFlags& flags) {
  const auto imported = calib::ReadMiddleburyPar(flags.middlebury, flags.width_px, flags.height_px);
  if (!imported.ok()) return Fail("import", imported.status());
  if (Status s = WriteCalibration(imported->calibration, flags.out); !s.ok()) {
    return Fail("import", s);
  }
  const auto& cameras = imported->calibration.cameras;
  std::cout << "wrote " << flags.out << ": " << cameras.size() << " cameras from "
            << flags.middlebury << " (" << ToString(cameras.front().id) << " = "
            << imported->image_names.front();
  if (cameras.size() > 1) {
    std::cout << " ... " << ToString(cameras.back().id) << " = " << imported->image_names.back();
  }
  std::cout << ", " << cameras.front().intrinsics.width_px << "x"
            << cameras.front().intrinsics.height_px << " px, no lens distortion)\n";
  return kExitOk;
}

}  // namespace

void RegisterCalibExportImportCommands(CLI::App& calib, RunFn* run) {
  auto export_flags = std::make_shared<ExportFlags>();
  CLI::App* exp = calib.add_subcommand(
      "export", "Write a studio calibration in another tool's format (COLMAP, Middlebury)");
  exp->add_option("--in", export_flags->in, "Ensemble calibration (OpenCV YAML)")->required();
  exp->add_option("--format", export_flags->format,
                  "colmap: a COLMAP text model (cameras.txt, images.txt, empty points3D.txt; "
                  "OPENCV or FULL_OPENCV cameras, principal point +0.5 px for COLMAP's pixel "
                  "centres); middlebury: a *_par.txt (P = K[R|t], no distortion)")
      ->required()
      ->check(CLI::IsMember({"colmap", "middlebury"}));
  exp->add_option("--out", export_flags->out,
                  "colmap: the model directory (created; its three files are replaced); "
                  "middlebury: the par file")
      ->required();
  exp->add_flag("--drop-distortion", export_flags->drop_distortion,
                "middlebury: write cameras that have lens distortion with their pinhole part "
                "only (right only for undistorted images); without it they are refused");
  exp->footer(
      "Images are named cam<id>.png. Example: ensemble calib export --in calib.yaml --format "
      "colmap --out sparse/0");
  exp->callback(
      [run, export_flags] { *run = [export_flags] { return RunExport(*export_flags); }; });

  auto import_flags = std::make_shared<ImportFlags>();
  CLI::App* imp = calib.add_subcommand(
      "import", "Read another tool's calibration (Middlebury *_par.txt) into Ensemble's YAML");
  imp->add_option("--middlebury", import_flags->middlebury,
                  "A Middlebury *_par.txt (first line the image count, then per image: name, K, "
                  "R, t row-major, P = K[R|t])")
      ->required()
      ->check(CLI::ExistingFile);
  imp->add_option("--out", import_flags->out, "Ensemble calibration to write (OpenCV YAML)")
      ->required();
  CLI::Option* width =
      imp->add_option("--width", import_flags->width_px,
                      "Image width in pixels (default: read from each image next to the par file)")
          ->check(CLI::PositiveNumber);
  CLI::Option* height =
      imp->add_option("--height", import_flags->height_px,
                      "Image height in pixels (default: read from each image next to the par file)")
          ->check(CLI::PositiveNumber);
  width->needs(height);
  height->needs(width);
  imp->footer(
      "Cameras get ids 0..N-1 in the file's order and no lens distortion. Example: ensemble calib "
      "import --middlebury dinoSR_par.txt --out calib.yaml");
  imp->callback(
      [run, import_flags] { *run = [import_flags] { return RunImport(*import_flags); }; });
}

}  // namespace ensemble::apps
