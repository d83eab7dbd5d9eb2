#include "common/process_signals.h"

#include <pthread.h>

namespace pb {

sigset_t BlockTerminationSignals(std::initializer_list<int> extra) {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  for (int s : extra) sigaddset(&signals, s);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

int WaitForSignal(const sigset_t& signals) {
  // sigwait fails only for a set with an invalid signal (EINVAL), which BlockTerminationSignals
  // never builds; it is not interrupted (no EINTR), so one call is the whole wait.
  int signal = 0;
  return sigwait(&signals, &signal) == 0 ? signal : -1;
}

}  // namespace pb
