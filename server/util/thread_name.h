// Names the calling thread for `top -H`, `ps -L`, gdb and perf (Linux keeps 15 characters).
// Header-only.
#pragma once

#include <pthread.h>

namespace uwb {

inline void NameThisThread(const char* name) { pthread_setname_np(pthread_self(), name); }

}  // namespace uwb
