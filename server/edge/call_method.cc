#include "server/edge/call_method.h"

#include <mutex>
#include <unordered_map>

namespace uwb::edge {
namespace {

class Recorder;

std::mutex& Mutex() {
  static std::mutex m;
  return m;
}
// Running calls by context. Few entries (one per call in flight).
std::unordered_map<const grpc::ServerContextBase*, Recorder*>& Calls() {
  static auto* calls = new std::unordered_map<const grpc::ServerContextBase*, Recorder*>();
  return *calls;
}

// Lives exactly as long as its call's ServerRpcInfo, which the ServerContext releases when the
// call ends.
class Recorder : public grpc::experimental::Interceptor {
 public:
  Recorder(const grpc::ServerContextBase* context, const char* method)
      : context_(context), method_(method == nullptr ? "unknown" : method) {
    std::lock_guard<std::mutex> lock(Mutex());
    Calls()[context_] = this;
  }
  ~Recorder() override {
    std::lock_guard<std::mutex> lock(Mutex());
    // A new call may already reuse the address if the old info outlived its context.
    if (auto it = Calls().find(context_); it != Calls().end() && it->second == this) {
      Calls().erase(it);
    }
  }
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    methods->Proceed();
  }
  const std::string& method() const { return method_; }

 private:
  const grpc::ServerContextBase* context_;
  const std::string method_;
};

class RecorderFactory : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new Recorder(info->server_context(), info->method());
  }
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> MethodRecorder() {
  return std::make_unique<RecorderFactory>();
}

std::string MethodOf(const grpc::ServerContextBase& context) {
  std::lock_guard<std::mutex> lock(Mutex());
  auto it = Calls().find(&context);
  return it == Calls().end() ? "unknown" : it->second->method();
}

}  // namespace uwb::edge
