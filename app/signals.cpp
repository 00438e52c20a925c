#include "signals.hpp"

#include <csignal>

namespace dem::app {

namespace {
std::atomic<bool> g_stop{false};  // NOLINT: a signal handler can reach nothing else
std::atomic<int> g_signal{0};     // NOLINT
void on_signal(int s) {
  g_signal.store(s);
  g_stop.store(true);
}
}  // namespace

StopOnSignal::StopOnSignal() {
  g_stop = false, g_signal = 0;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
StopOnSignal::~StopOnSignal() {
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}
const std::atomic<bool>* StopOnSignal::flag() const {
  return &g_stop;
}
int StopOnSignal::signal() const {
  return g_signal.load();
}

}  // namespace dem::app
