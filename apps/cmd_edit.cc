// `ensemble edit`: two separately captured takes composed into one synchronized interaction, as
// an edit spec asks (edit/spec.h).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <numbers>

#include "apps/commands.h"
#include "edit/editor.h"
#include "edit/spec.h"

namespace ensemble::apps {

namespace {

struct EditFlags {
  std::string spec_path;
  std::string out_dir;
  int threads = 2;
  int render_every = 50;
  bool exhaustive = false;
  bool no_meshes = false;
  bool check_baseline = false;
};

int Fail(const Status& status) {
  std::cerr << "ensemble edit: " << status.message() << "\n";
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
}

int Run(const EditFlags& flags) {
  Result<edit::EditSpec> spec = edit::ReadEditSpec(flags.spec_path);
  if (!spec.ok()) return Fail(spec.status());
  edit::EditOptions options;
  options.threads = flags.threads;
  options.exhaustive_too = flags.exhaustive;
  const auto start = std::chrono::steady_clock::now();
  options.progress = [&](const std::string& stage, int done, int total) {
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "edit: %s %d/%d (%.1f s)\n", stage.c_str(), done, total, s);
  };
  options.baseline_only = flags.check_baseline;
  Result<edit::EditResult> result = edit::RunEdit(*spec, options);
  if (!result.ok()) return Fail(result.status());
  if (flags.check_baseline) {
    int satisfied = 0;
    for (const edit::KeySegmentOutcome& k : result->key_segments) {
      satisfied += k.baseline_satisfied;
      std::printf("  %-16s %-5s at the baseline: %s\n", k.name.c_str(), k.type.c_str(),
                  k.baseline_satisfied ? "satisfied" : k.baseline_failed.c_str());
    }
    std::printf("the baseline satisfies %d of %zu key segments\n", satisfied,
                result->key_segments.size());
    return satisfied == static_cast<int>(result->key_segments.size()) ? kExitOk : kExitFailure;
  }
  edit::EditOutputOptions out;
  out.render_every = flags.render_every;
  out.write_meshes = !flags.no_meshes;
  const Status written = edit::WriteEditOutputs(*spec, *result, flags.out_dir, out);
  if (!written.ok()) return Fail(written);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  int satisfied = 0;
  for (const edit::KeySegmentOutcome& k : result->key_segments) {
    satisfied += k.constraints_satisfied;
    std::printf("  %-16s %-5s L %.2f m, θA %+.1f°, θB %+.1f°: %lld accepted of %lld tested%s\n",
                k.name.c_str(), k.type.c_str(), k.chosen.distance_m,
                k.chosen.theta_a_rad * 180 / std::numbers::pi,
                k.chosen.theta_b_rad * 180 / std::numbers::pi,
                static_cast<long long>(k.accepted_samples), static_cast<long long>(k.tests_run),
                k.constraints_satisfied ? "" : (", FAILS: " + k.failed).c_str());
  }
  std::printf(
      "edited %zu frames, %d of %zu key segments satisfied, into %s in %.1f s (load %.1f, "
      "search %.1f, optimize %.1f)\n",
      result->a.size(), satisfied, result->key_segments.size(), flags.out_dir.c_str(), seconds,
      result->seconds_load, result->seconds_search, result->seconds_optimize);
  return satisfied == static_cast<int>(result->key_segments.size()) ? kExitOk : kExitFailure;
}

}  // namespace

void RegisterEditCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<EditFlags>();
  CLI::App* cmd = app.add_subcommand(
      "edit",
      "Compose two separately captured actors into one synchronized interaction (the paper's "
      "Section 4): per key segment of the spec, the placements that satisfy its interaction, "
      "mutual visibility and fidelity, searched coarse to fine; one per key segment by dynamic "
      "programming; transitional segments by path optimization. Writes OUT/transforms.json, "
      "OUT/metrics.json, OUT/meshes/FFFFF.ply, OUT/frames/FFFFF.png and OUT/report.html. "
      "`ensemble sim render --actors separate --write-edit-spec` writes a spec for the simulator");
  cmd->add_option("--spec", flags->spec_path, "The edit spec (YAML; see edit/spec.h)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", flags->out_dir, "Output directory (not needed with --check-baseline)");
  cmd->add_option("--threads", flags->threads, "Threads for loading")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  cmd->add_option("--render-every", flags->render_every,
                  "Render every N-th frame of the combined scene for the report (0: none)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  cmd->add_flag("--exhaustive", flags->exhaustive,
                "Also search every placement exhaustively, to compare with coarse to fine "
                "(metrics.json)");
  cmd->add_flag("--no-meshes", flags->no_meshes, "Do not write the combined meshes");
  cmd->add_flag("--check-baseline", flags->check_baseline,
                "Only test the spec's initial placement against every key segment's constraints "
                "(exit 0 when it satisfies them all); writes nothing");
  cmd->callback([run, flags] {
    if (flags->out_dir.empty() && !flags->check_baseline) throw CLI::RequiredError("--out");
    *run = [flags] { return Run(*flags); };
  });
}

}  // namespace ensemble::apps
