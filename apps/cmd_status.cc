// `ensemble status [--config studio.yaml | --endpoint E] [--json] [--watch]`: what a running
// capture says about itself (per camera: connected, fps, frames lost; frame sets, latency), read
// from its health endpoint.
#include <chrono>
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "capture/health.h"
#include "core/studio_config.h"
#include "core/transport.h"
#include "core/wire.h"

namespace ensemble::apps {

namespace {

struct StatusFlags {
  std::string config;
  std::string endpoint;
  bool json = false;
  bool watch = false;
  double timeout_s = 3;
};

int RunStatus(const StatusFlags& flags) {
  std::string endpoint = flags.endpoint;
  if (endpoint.empty()) {
    if (flags.config.empty()) {
      endpoint = TransportOptions().health_endpoint;
    } else {
      const auto config = LoadStudioConfig(flags.config);
      if (!config.ok()) {
        std::cerr << "ensemble status: " << config.status().message() << "\n";
        return kExitUsage;
      }
      endpoint = config->transport.health_endpoint;
    }
  }
  zmq::context_t context(1);
  zmq::socket_t sub(context, zmq::socket_type::sub);
  try {
    sub.set(zmq::sockopt::subscribe, "");
    sub.set(zmq::sockopt::linger, 0);
    sub.connect(endpoint);
  } catch (const zmq::error_t& e) {
    std::cerr << "ensemble status: cannot connect to '" << endpoint << "': " << e.what() << "\n";
    return kExitUsage;
  }
  const auto wait = std::chrono::milliseconds(static_cast<int>(flags.timeout_s * 1000));
  while (true) {
    auto received = ReceiveMessage(sub, wait);
    if (!received.ok() || !received->has_value()) {
      std::cerr << "ensemble status: no capture answers on " << endpoint << " within "
                << flags.timeout_s << " s; is `ensemble capture` running with this config?\n";
      return kExitFailure;
    }
    auto message = wire::DecodeJson((*received)->metadata_bytes(), (*received)->payload_bytes());
    if (!message.ok() || message->subject != "health") continue;
    auto health = capture::StudioHealthFromJson(message->object);
    if (!health.ok()) {
      std::cerr << "ensemble status: " << health.status().message() << "\n";
      return kExitFailure;
    }
    if (flags.json) {
      std::cout << capture::ToJson(*health).dump() << std::endl;
    } else {
      std::cout << capture::FormatStudioHealth(*health) << std::flush;
    }
    if (!flags.watch) return kExitOk;
  }
}

}  // namespace

void RegisterStatusCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<StatusFlags>();
  CLI::App* status = app.add_subcommand(
      "status", "Show a running capture's health: cameras, frame rates, frames lost, latency");
  status->add_option("--config", flags->config,
                     "The studio config whose transport.health the capture publishes on");
  status->add_option("--endpoint", flags->endpoint,
                     "The health endpoint itself (default: the default config's)");
  status->add_flag("--json", flags->json, "One JSON object per snapshot");
  status->add_flag("--watch", flags->watch, "Keep printing every snapshot (Ctrl-C stops)");
  status->add_option("--timeout", flags->timeout_s, "Seconds to wait for a snapshot")
      ->capture_default_str();
  status->callback([run, flags] { *run = [flags] { return RunStatus(*flags); }; });
}

}  // namespace ensemble::apps
