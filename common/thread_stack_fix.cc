// Raises every thread stack an executable's libraries ask for to at least 1 MiB.
//
// Debian's civetweb (the HTTP server behind prometheus-cpp's Exposer) starts its threads with
// ~100 KiB stacks, and glibc carves the static TLS of every loaded library out of each thread's
// stack. With OpenBLAS, glog and torch loaded that TLS is ~108 KiB, pthread_create fails and the
// Exposer throws "null context when constructing CivetServer" (build-stack.md, pitfall 2).
// Defining the symbol in the executable (exported with --export-dynamic-symbol, see
// common/CMakeLists.txt) interposes it before libc for every shared library.
#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>

#include <algorithm>
#include <cstddef>

namespace {

constexpr size_t kMinThreadStackBytes = size_t(1) << 20;

using SetStackSizeFn = int (*)(pthread_attr_t*, size_t);

SetStackSizeFn NextSetStackSize() {
  static const SetStackSizeFn next =
      reinterpret_cast<SetStackSizeFn>(dlsym(RTLD_NEXT, "pthread_attr_setstacksize"));
  return next;
}

}  // namespace

extern "C" int pthread_attr_setstacksize(pthread_attr_t* attr, size_t stack_size) {
  const SetStackSizeFn next = NextSetStackSize();
  if (next == nullptr) return ENOSYS;
  return next(attr, std::max(stack_size, kMinThreadStackBytes));
}
