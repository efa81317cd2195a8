// `ensemble sim list|render`: the simulated studio.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "core/studio_config.h"
#include "simulators/edit_spec_writer.h"
#include "simulators/scene_spec.h"
#include "simulators/studio_sim.h"

namespace ensemble::apps {

namespace {

struct RenderFlags {
  sim::SimOptions options;
  std::string scene;
  // The flags that a scene spec also sets: given on the command line, they win.
  std::vector<CLI::Option*> scene_overrides;
  std::string actors = "both";
  std::string pixel_format = "BayerGR8";
  std::string backdrop = "uniform";
  std::string out;
  bool no_truth_frames = false;
  bool write_edit_spec = false;
};

// One line of progress on stderr, at most once a second, with an ETA.
class Progress {
 public:
  void operator()(std::int64_t done, std::int64_t total) {
    const auto now = std::chrono::steady_clock::now();
    if (done < total && now - last_ < std::chrono::seconds(1)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = done > 0 ? elapsed * (total - done) / done : 0;
    std::fprintf(stderr, "\rsim: frame %lld/%lld (%.0f%%), %.1f s elapsed, ETA %.0f s   ",
                 static_cast<long long>(done), static_cast<long long>(total), 100.0 * done / total,
                 elapsed, eta);
    if (done == total) std::fprintf(stderr, "\n");
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

int RunRender(RenderFlags& flags) {
  sim::SimOptions& o = flags.options;
  if (!flags.scene.empty()) {
    sim::SimOptions from_scene;
    if (Status s = sim::LoadSceneSpec(flags.scene, &from_scene); !s.ok()) {
      std::cerr << "ensemble sim render: " << s.message() << "\n";
      return kExitUsage;
    }
    auto given = [&](const char* name) {
      for (CLI::Option* opt : flags.scene_overrides) {
        if (opt->get_name() == name && opt->count() > 0) return true;
      }
      return false;
    };
    if (!given("--cameras")) o.rig.camera_count = from_scene.rig.camera_count;
    if (!given("--width")) o.rig.width_px = from_scene.rig.width_px;
    if (!given("--height")) o.rig.height_px = from_scene.rig.height_px;
    if (!given("--pixel-format"))
      flags.pixel_format = std::string(PixelFormatName(from_scene.pixel_format));
    if (!given("--backdrop"))
      flags.backdrop =
          from_scene.look.backdrop == sim::Backdrop::kChromaGreen ? "green" : "uniform";
    if (!given("--color-variation")) o.color_variation = from_scene.color_variation;
    const auto keep = o.rig;
    o.rig = from_scene.rig;
    o.rig.camera_count = keep.camera_count;
    o.rig.width_px = keep.width_px;
    o.rig.height_px = keep.height_px;
    o.look = from_scene.look;
    o.given_offsets = from_scene.given_offsets;
  }
  const auto actors = sim::ActorsModeFromName(flags.actors);
  const auto format = PixelFormatFromName(flags.pixel_format);
  if (!actors) {
    std::cerr << "ensemble sim render: --actors must be both, A, B or separate\n";
    return kExitUsage;
  }
  if (!format) {
    std::cerr << "ensemble sim render: --pixel-format must be one of "
              << SupportedPixelFormatNames() << "\n";
    return kExitUsage;
  }
  o.actors = *actors;
  o.pixel_format = *format;
  o.look.backdrop =
      flags.backdrop == "green" ? sim::Backdrop::kChromaGreen : sim::Backdrop::kUniform;
  if (flags.write_edit_spec && o.actors != sim::ActorsMode::kSeparate) {
    std::cerr << "ensemble sim render: --write-edit-spec is for two separately captured takes: "
                 "add --actors separate\n";
    return kExitUsage;
  }
  if (flags.write_edit_spec && flags.no_truth_frames) {
    std::cerr << "ensemble sim render: --write-edit-spec needs the per-frame truth occupancy and "
                 "meshes the spec points at: drop --no-truth-frames\n";
    return kExitUsage;
  }
  if (flags.no_truth_frames) o.write_silhouettes = o.write_occupancy = o.write_meshes = false;
  if (Status s = o.Validate(); !s.ok()) {
    std::cerr << "ensemble sim render: " << s.message() << "\n";
    return kExitUsage;
  }
  if (flags.write_edit_spec) {
    // Before rendering: a spec that cannot be written (a take cut short) fails at once.
    const sim::Scenario& scenario = *sim::FindScenario(o.scenario);
    if (const auto text = sim::EditSpecYaml(scenario, sim::PlanTakes(scenario, o)); !text.ok()) {
      std::cerr << "ensemble sim render: --write-edit-spec: " << text.status().message() << "\n";
      return kExitUsage;
    }
  }
  Progress progress;
  const auto summary = sim::RenderTakes(o, flags.out, std::ref(progress));
  if (!summary.ok()) {
    std::cerr << "ensemble sim render: " << summary.status().message() << "\n";
    return summary.status().code() == StatusCode::kAlreadyExists ? kExitUsage : kExitFailure;
  }
  for (const auto& dir : summary->take_dirs)
    std::cout << "wrote take " << dir << " (truth in " << dir << "/truth)\n";
  std::cout << summary->frames_written << " frame sets in " << summary->seconds << " s\n";
  if (flags.write_edit_spec) {
    const sim::Scenario& scenario = *sim::FindScenario(o.scenario);
    const auto spec = sim::WriteEditSpec(scenario, sim::PlanTakes(scenario, o), flags.out);
    if (!spec.ok()) {
      std::cerr << "ensemble sim render: " << spec.status().message() << "\n";
      return kExitFailure;
    }
    std::cout << "wrote edit spec " << *spec << " (the truth's key segments of takes A and B)\n";
  }
  return kExitOk;
}

}  // namespace

void RegisterSimCommand(CLI::App& app, RunFn* run) {
  CLI::App* sim_cmd =
      app.add_subcommand("sim", "The simulated studio: scenarios rendered as takes, with truth");
  sim_cmd->require_subcommand(1);

  CLI::App* list = sim_cmd->add_subcommand("list", "List the scenarios");
  list->callback([run] {
    *run = [] {
      for (const auto& s : sim::AllScenarios()) {
        std::printf("%-11s %4d frames  %s\n", s.name.c_str(), s.frame_count, s.description.c_str());
      }
      return kExitOk;
    };
  });

  auto flags = std::make_shared<RenderFlags>();
  sim::SimOptions& o = flags->options;
  CLI::App* render = sim_cmd->add_subcommand(
      "render",
      "Render a scenario into a take (the recorder's format) with its truth in DIR/truth");
  render->add_option("--scenario", o.scenario, "Scenario name (see `ensemble sim list`)")
      ->capture_default_str();
  render
      ->add_option(
          "--actors", flags->actors,
          "both | A | B | separate (two takes DIR/A and DIR/B, each actor alone with its own "
          "spatial offset and time warp)")
      ->capture_default_str();
  render->add_option("--frames", o.frames, "Frames per take (0: the whole scenario)")
      ->capture_default_str();
  render
      ->add_option(
          "--frame-step", o.frame_step,
          "Render every N-th frame only, at the studio rate / N (a lighter take of the same "
          "board path or performance: frame i is the full take's frame i x N)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  render->add_option("--scene", flags->scene,
                     "A scene spec (YAML: rig, image, studio, lights, separate offsets; see "
                     "docs/examples/scene.yaml); flags given as well win");
  auto& overrides = flags->scene_overrides;
  overrides.push_back(render->add_option("--cameras", o.rig.camera_count, "Cameras on the ring")
                          ->check(CLI::Range(1, 256))
                          ->capture_default_str());
  overrides.push_back(render->add_option("--width", o.rig.width_px, "Image width in pixels")
                          ->capture_default_str());
  overrides.push_back(render->add_option("--height", o.rig.height_px, "Image height in pixels")
                          ->capture_default_str());
  overrides.push_back(render
                          ->add_option("--pixel-format", flags->pixel_format,
                                       "Mono8, BayerRG8, BayerGR8, BayerGB8, BayerBG8 or RGB8")
                          ->capture_default_str());
  overrides.push_back(
      render->add_option("--backdrop", flags->backdrop, "uniform | green (chroma key)")
          ->check(CLI::IsMember({"uniform", "green"}))
          ->capture_default_str());
  overrides.push_back(render->add_flag(
      "--color-variation", o.color_variation,
      "Give each camera its own colour response (gain, gamma, channel mix, vignetting)"));
  render->add_option("--voxel", o.voxel_m, "Voxel size of the truth occupancy (m)")
      ->capture_default_str();
  render->add_flag(
      "--no-truth-frames", flags->no_truth_frames,
      "Skip per-frame truth images, occupancy and meshes (truth.json is still written)");
  render->add_flag("--write-edit-spec", flags->write_edit_spec,
                   "With --actors separate: also write DIR/edit.yaml, an edit spec of takes A and "
                   "B for `ensemble edit` (the truth's key segments at each take's frames, "
                   "interest and never-touch parts, identity baseline)");
  render->add_option("--seed", o.seed, "Seed of the rig, the offsets and the noise")
      ->capture_default_str();
  render->add_option("--threads", o.threads, "Render threads (0: one per core)")
      ->capture_default_str();
  render->add_option("--out", flags->out, "Output directory (must not hold a take)")->required();
  render->callback([run, flags] { *run = [flags] { return RunRender(*flags); }; });
}

}  // namespace ensemble::apps
