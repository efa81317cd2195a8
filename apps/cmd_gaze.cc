// `ensemble gaze`: a recorded take's actors' 3D gaze per frame (in progress).
#include "apps/commands.h"

namespace ensemble::apps {

void RegisterGazeCommand(CLI::App& app, RunFn* run) {
  (void)app;
  (void)run;
}

}  // namespace ensemble::apps
