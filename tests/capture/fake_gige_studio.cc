// `fake_gige_studio --addresses A,B,.. [--lost-ratio R]`: Aravis fake GigE Vision cameras at
// those addresses (serial GV<last octet>), in a process of their own at real-time priority, as
// cameras are hardware of their own: their frame clocks do not wait for the host under test. Their
// pixels are the pattern of fake_gige.h (camera k has seed k + 1). Prints "ready" once every camera
// listens, and runs until its standard input closes or it is killed.
#include <glib.h>
#include <sched.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "tests/capture/fake_gige.h"

// Aravis 0.8.26's fake camera computes its poll timeout as an unsigned (next frame − now): when
// the clock passes the frame's time between its loop check and that computation, the difference
// wraps, is clamped to 100 ms, and the frame goes out 100 ms late, its slot lost. This process's
// wall clock, as GLib (and so the fake) reads it, is whole milliseconds: frame times are too (the
// fake's grid is its period), so the clock cannot pass one between the two reads unless the
// thread stalls a full millisecond there. Frame timestamps are then whole milliseconds, well
// within what numbering frames needs (half a period).
extern "C" gint64 g_get_real_time(void) {
  timespec now{};
  clock_gettime(CLOCK_REALTIME, &now);
  const gint64 us = gint64{now.tv_sec} * 1'000'000 + now.tv_nsec / 1000;
  return us - us % 1000;
}

int main(int argc, char** argv) {
  std::vector<std::string> addresses;
  double lost_ratio = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--addresses") {
      const std::string list = argv[i + 1];
      for (std::size_t at = 0; at <= list.size();) {
        const std::size_t comma = std::min(list.find(',', at), list.size());
        addresses.push_back(list.substr(at, comma - at));
        at = comma + 1;
      }
    } else if (flag == "--lost-ratio") {
      lost_ratio = std::atof(argv[i + 1]);
    } else {
      std::fprintf(stderr, "fake_gige_studio: unknown flag %s\n", argv[i]);
      return 2;
    }
  }
  // The fakes' threads inherit this: their frame clocks keep time under any load of the host
  // (Aravis' fake sends a frame 100 ms late when its thread wakes after the frame's time).
  sched_param priority{};
  priority.sched_priority = 10;
  if (sched_setscheduler(0, SCHED_FIFO, &priority) != 0)
    std::fprintf(stderr, "fake_gige_studio: no real-time priority (%s)\n", std::strerror(errno));
  std::vector<std::unique_ptr<ensemble::testing::FakeGigECamera>> fakes;
  for (std::size_t c = 0; c < addresses.size(); ++c) {
    const std::string& address = addresses[c];
    fakes.push_back(std::make_unique<ensemble::testing::FakeGigECamera>(
        address, "GV" + address.substr(address.rfind('.') + 1), c + 1, lost_ratio));
    if (!fakes.back()->running()) {
      std::fprintf(stderr, "fake_gige_studio: no camera at %s (is the address on lo?)\n",
                   address.c_str());
      return 1;
    }
  }
  std::printf("ready\n");
  std::fflush(stdout);
  char byte;
  while (::read(STDIN_FILENO, &byte, 1) > 0) {
  }
  return 0;
}
