// `fake_gige_studio --first-host N --count K [--lost-ratio R] [--prefix S]`: Aravis fake GigE
// Vision cameras at 127.0.0.N.., in a process of their own at real-time priority, as cameras are
// hardware of their own: their frame clocks do not wait for the host under test. Their pixels
// are the pattern of fake_gige.h (camera k has seed k + 1). Prints "ready" once every camera
// listens, and runs until its standard input closes or it is killed.
#include <sched.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "tests/capture/fake_gige.h"

int main(int argc, char** argv) {
  int first = 2, count = 1;
  double lost_ratio = 0;
  std::string prefix = "GV";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--first-host")
      first = std::atoi(argv[i + 1]);
    else if (flag == "--count")
      count = std::atoi(argv[i + 1]);
    else if (flag == "--lost-ratio")
      lost_ratio = std::atof(argv[i + 1]);
    else if (flag == "--prefix")
      prefix = argv[i + 1];
    else {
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
  for (int c = 0; c < count; ++c) {
    const std::string address = "127.0.0." + std::to_string(first + c);
    fakes.push_back(std::make_unique<ensemble::testing::FakeGigECamera>(
        address, prefix + std::to_string(first + c), c + 1, lost_ratio));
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
