#include "capture/health.h"

#include <cstdio>

namespace ensemble::capture {

nlohmann::json ToJson(const StudioHealth& h) {
  nlohmann::json cameras = nlohmann::json::array();
  for (const CameraStatus& c : h.cameras) {
    cameras.push_back({{"id", c.id.value()},
                       {"description", c.description},
                       {"connected", c.connected},
                       {"fps", c.fps},
                       {"frames_sent", c.frames_sent},
                       {"frames_shed", c.frames_shed},
                       {"frames_damaged", c.frames_damaged},
                       {"frames_underrun", c.frames_underrun},
                       {"frames_missing", c.frames_missing},
                       {"disconnects", c.disconnects}});
  }
  return {{"host_ns", h.host_ns},
          {"uptime_s", h.uptime_s},
          {"cameras", cameras},
          {"frame_sets", {{"complete", h.complete_sets}, {"incomplete", h.incomplete_sets}}},
          {"latency_ms", {{"p50", h.latency_p50_ms}, {"p99", h.latency_p99_ms}}},
          {"frame_sets_recorded", h.frame_sets_recorded},
          {"frame_sets_not_recorded", h.frame_sets_not_recorded},
          {"record_backlog_mib", h.record_backlog_mib},
          {"take_dir", h.take_dir}};
}

Result<StudioHealth> StudioHealthFromJson(const nlohmann::json& j) {
  try {
    StudioHealth h;
    h.host_ns = j.at("host_ns").get<std::int64_t>();
    h.uptime_s = j.at("uptime_s").get<double>();
    for (const auto& c : j.at("cameras")) {
      CameraStatus s;
      s.id = CameraId(c.at("id").get<std::uint16_t>());
      s.description = c.at("description").get<std::string>();
      s.connected = c.at("connected").get<bool>();
      s.fps = c.at("fps").get<double>();
      s.frames_sent = c.at("frames_sent").get<std::int64_t>();
      s.frames_shed = c.at("frames_shed").get<std::int64_t>();
      s.frames_damaged = c.at("frames_damaged").get<std::int64_t>();
      s.frames_underrun = c.at("frames_underrun").get<std::int64_t>();
      s.frames_missing = c.at("frames_missing").get<std::int64_t>();
      s.disconnects = c.at("disconnects").get<std::int64_t>();
      h.cameras.push_back(std::move(s));
    }
    h.complete_sets = j.at("frame_sets").at("complete").get<std::int64_t>();
    h.incomplete_sets = j.at("frame_sets").at("incomplete").get<std::int64_t>();
    h.latency_p50_ms = j.at("latency_ms").at("p50").get<double>();
    h.latency_p99_ms = j.at("latency_ms").at("p99").get<double>();
    h.frame_sets_recorded = j.at("frame_sets_recorded").get<std::int64_t>();
    // Absent from the health of older builds.
    h.frame_sets_not_recorded = j.value("frame_sets_not_recorded", std::int64_t{0});
    h.record_backlog_mib = j.value("record_backlog_mib", 0.0);
    h.take_dir = j.at("take_dir").get<std::string>();
    return h;
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgument(std::string("not a health message: ") + e.what());
  }
}

std::string FormatStudioHealth(const StudioHealth& h) {
  std::string out;
  char line[256];
  std::snprintf(
      line, sizeof line,
      "up %.1f s; frame sets %lld complete, %lld incomplete; assembly latency p50 %.2f ms, "
      "p99 %.2f ms\n",
      h.uptime_s, static_cast<long long>(h.complete_sets),
      static_cast<long long>(h.incomplete_sets), h.latency_p50_ms, h.latency_p99_ms);
  out += line;
  if (!h.take_dir.empty()) {
    std::snprintf(line, sizeof line, "%.0f MiB", h.record_backlog_mib);
    out += "recording to " + h.take_dir + ": " + std::to_string(h.frame_sets_recorded) +
           " frame sets written, " + line + " waiting";
    if (h.frame_sets_not_recorded > 0) {
      out +=
          "; " + std::to_string(h.frame_sets_not_recorded) + " DROPPED (the disk does not keep up)";
    }
    out += "\n";
  }
  out += "camera  state      fps    sent    shed  damaged  underrun  missing  lost  device\n";
  for (const CameraStatus& c : h.cameras) {
    std::snprintf(line, sizeof line, "%-7s %-9s %5.1f %7lld %7lld %8lld %9lld %8lld %5lld  %s\n",
                  ToString(c.id).c_str(), c.connected ? "ok" : "GONE", c.fps,
                  static_cast<long long>(c.frames_sent), static_cast<long long>(c.frames_shed),
                  static_cast<long long>(c.frames_damaged),
                  static_cast<long long>(c.frames_underrun),
                  static_cast<long long>(c.frames_missing), static_cast<long long>(c.disconnects),
                  c.description.c_str());
    out += line;
  }
  return out;
}

}  // namespace ensemble::capture
