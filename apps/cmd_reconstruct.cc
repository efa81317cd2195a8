// `ensemble reconstruct`: a recorded take into meshes and occupancy grids (offline), and its
// subcommand `worker` (live, apps/cmd_reconstruct_worker.cc).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "reconstruct/pipeline.h"

namespace ensemble::apps {

namespace {

struct ReconstructFlags {
  std::string take_dir;
  std::string out_dir;
  std::string calib_path;
  std::string background_take;
  std::string color_path;
  double voxel_m = 0.005;
  std::string volume;  // "xmin,ymin,zmin,xmax,ymax,zmax"
  std::string method = "statistical";
  std::string outside = "keep";
  int workers = 0;
  int margin_px = 0;
  std::int64_t first = 0;
  std::int64_t last = -1;
  int step = 1;
  bool no_color = false;
  bool no_glb = false;
  bool no_ply = false;
  bool draco = false;
  bool silhouettes = false;
  bool backgrounds = false;
};

int Fail(const Status& status) {
  std::cerr << "ensemble reconstruct: " << status.message() << "\n";
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
}

int Run(const ReconstructFlags& flags) {
  reconstruct::TakeReconstructOptions options;
  reconstruct::ReconstructOptions& ro = options.reconstruct;
  const auto method = reconstruct::SilhouetteMethodFromName(flags.method);
  if (!method) {
    return Fail(InvalidArgument("--silhouettes '" + flags.method + "': expected one of " +
                                reconstruct::SilhouetteMethodNames()));
  }
  ro.silhouettes.method = *method;
  Result<VoxelGridSpec> grid = reconstruct::VolumeFromText(flags.volume, flags.voxel_m);
  if (!grid.ok()) return Fail(InvalidArgument("--volume/--voxel: " + grid.status().message()));
  ro.hull.grid = *grid;
  if (flags.outside == "carve") {
    ro.hull.outside = reconstruct::OutsideImage::kCarve;
  } else if (flags.outside != "keep") {
    return Fail(InvalidArgument("--outside '" + flags.outside + "': expected carve or keep"));
  }
  ro.color_vertices = !flags.no_color;
  ro.silhouette_margin_px = flags.margin_px;
  options.calibration_path = flags.calib_path;
  options.background_take = flags.background_take;
  options.color_path = flags.color_path;
  options.first_frame = flags.first;
  options.last_frame = flags.last;
  options.frame_step = flags.step;
  options.workers = flags.workers;
  options.write_glb = !flags.no_glb;
  options.write_ply = !flags.no_ply;
  options.draco = flags.draco;
  options.write_silhouettes = flags.silhouettes;
  options.write_backgrounds = flags.backgrounds;

  const auto start = std::chrono::steady_clock::now();
  auto last_print = start - std::chrono::seconds(10);
  auto progress = [&](std::int64_t done, std::int64_t total) {
    const auto now = std::chrono::steady_clock::now();
    if (now - last_print < std::chrono::seconds(1) && done != total) return;
    last_print = now;
    const double s = std::chrono::duration<double>(now - start).count();
    const double rate = done / std::max(s, 1e-9);
    const int width = 30;
    const int filled = static_cast<int>(width * done / std::max<std::int64_t>(total, 1));
    std::fprintf(stderr, "reconstruct: [%s%s] %lld/%lld frame sets, %.2f/s, ETA %.0f s\n",
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(),
                 static_cast<long long>(done), static_cast<long long>(total), rate,
                 (total - done) / std::max(rate, 1e-9));
  };
  Result<reconstruct::TakeReconstructSummary> summary =
      reconstruct::ReconstructTake(flags.take_dir, flags.out_dir, options, progress);
  if (!summary.ok()) return Fail(summary.status());
  std::printf(
      "reconstructed %lld frame sets into %s in %.1f s (median %.0f ms per set, hull + "
      "mesh %.0f ms)\n",
      static_cast<long long>(summary->frames_done), summary->out_dir.c_str(), summary->seconds,
      1e3 * summary->median_frame_s, 1e3 * summary->median_hull_mesh_s);
  if (!summary->failures.empty()) {
    std::fprintf(stderr, "ensemble reconstruct: %zu frame sets failed:\n",
                 summary->failures.size());
    for (const std::string& f : summary->failures) std::fprintf(stderr, "  %s\n", f.c_str());
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

void RegisterReconstructCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<ReconstructFlags>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "Reconstruct a recorded take: per frame set, silhouettes against a background learned from "
      "an empty-studio take, the visual hull, a watertight mesh coloured from the cameras. "
      "Writes OUT/meshes/FFFFF.{ply,glb}, OUT/occupancy/FFFFF.occ and OUT/reconstruction.json. "
      "Live: `ensemble reconstruct worker`");
  cmd->require_subcommand(0, 1);
  cmd->add_option("--take", flags->take_dir, "The take to reconstruct")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--out", flags->out_dir, "Output directory (default: TAKE/results)");
  cmd->add_option("--calib", flags->calib_path,
                  "Studio calibration (OpenCV YAML; default: the take's calibration.yaml)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--background", flags->background_take,
                  "A take of the empty studio, for the background models (default: take.json's "
                  "extra.background_take)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--color", flags->color_path,
                  "Colour correction from `ensemble calib color` (default: none)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--voxel", flags->voxel_m, "Voxel size in metres")->capture_default_str();
  cmd->add_option("--volume", flags->volume,
                  "The volume carved: xmin,ymin,zmin,xmax,ymax,zmax in metres (default: "
                  "-1,-1,0,1,1,2)");
  cmd->add_option("--silhouettes", flags->method,
                  "Background subtraction: statistical (shadow-suppressing), chroma_key (green "
                  "backdrop) or mog2")
      ->capture_default_str();
  cmd->add_option("--outside", flags->outside,
                  "A voxel a camera cannot see: keep (that camera has no say) or carve (every "
                  "camera must see it)")
      ->capture_default_str();
  cmd->add_option("--margin", flags->margin_px,
                  "Grow every silhouette by this many pixels before carving")
      ->check(CLI::Range(0, 16))
      ->capture_default_str();
  cmd->add_option("--workers", flags->workers, "Frame sets at once (0: one per core)")
      ->capture_default_str();
  cmd->add_option("--first", flags->first, "First frame")->capture_default_str();
  cmd->add_option("--last", flags->last, "Last frame, inclusive (-1: the take's last)")
      ->capture_default_str();
  cmd->add_option("--step", flags->step, "Every N-th frame")->capture_default_str();
  cmd->add_flag("--no-color", flags->no_color, "Leave the meshes uncoloured");
  cmd->add_flag("--no-glb", flags->no_glb, "Do not write glTF files");
  cmd->add_flag("--no-ply", flags->no_ply, "Do not write PLY files");
  cmd->add_flag("--draco", flags->draco, "Draco-compress the glTF meshes");
  cmd->add_flag("--write-silhouettes", flags->silhouettes,
                "Also write every silhouette as OUT/silhouettes/camN/FFFFF.png");
  cmd->add_flag("--write-backgrounds", flags->backgrounds,
                "Also write the background models as OUT/background/camN.bgm (about 29 MB per "
                "UXGA camera)");
  RegisterReconstructWorkerCommand(*cmd, run);
  cmd->callback([run, flags, cmd] {
    if (cmd->get_subcommands().empty()) {
      if (flags->take_dir.empty()) {
        throw CLI::RequiredError("--take (or the `worker` subcommand)");
      }
      *run = [flags] { return Run(*flags); };
    }
  });
}

}  // namespace ensemble::apps
