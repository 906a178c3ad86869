#include "server/rpc/malformed_request.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace uwb::rpc {
namespace {

class Rewriter : public grpc::experimental::Interceptor {
 public:
  explicit Rewriter(const char* method) : method_(method == nullptr ? "this method" : method) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      // Our handlers never answer INTERNAL without a message; gRPC's failed parse does.
      if (status.error_code() == grpc::StatusCode::INTERNAL && status.error_message().empty()) {
        methods->ModifySendStatus(grpc::Status(
            grpc::StatusCode::INVALID_ARGUMENT,
            absl::StrCat("the request to ", method_,
                         " does not parse as its protobuf message (malformed bytes, or a string "
                         "field that is not UTF-8); see proto/uwb/v1 for the message")));
      }
    }
    methods->Proceed();
  }

 private:
  const std::string method_;
};

class RewriterFactory : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new Rewriter(info->method());
  }
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
MalformedRequestInterceptor() {
  return std::make_unique<RewriterFactory>();
}

}  // namespace uwb::rpc
