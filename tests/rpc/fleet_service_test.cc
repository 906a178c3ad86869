// The fleet registry through the real server: CreateDevice only creates and UpdateDevice only
// updates, decided in the store's own transaction, so clients racing to create one device get
// exactly one success (the server used to check, then write) and an update of a device that
// does not exist creates nothing.
#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

class FleetServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = test::StartServer(dir_, test::WithTestTokens());
    ASSERT_NE(server_, nullptr);
    op_ = test::ConnectionTo(*server_, test::kOperatorToken);
    stub_ = v1::Fleet::NewStub(*client::MakeChannel(op_));
  }

  grpc::Status Create(const std::string& id, v1::Device* out) {
    v1::CreateDeviceRequest request;
    request.mutable_device()->set_id(id);
    request.mutable_device()->set_role(v1::DEVICE_ROLE_TAG);
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    return stub_->CreateDevice(&context, request, out);
  }

  test::TempDir dir_{"fleet-service"};
  std::unique_ptr<UwbServer> server_;
  client::Connection op_;
  std::unique_ptr<v1::Fleet::Stub> stub_;
};

TEST_F(FleetServiceTest, ClientsRacingToCreateOneDeviceGetExactlyOneSuccess) {
  constexpr int kClients = 4, kIds = 25;
  std::atomic<int> created{0}, already{0}, other{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < kClients; ++c) {
    clients.emplace_back([&] {
      for (int k = 0; k < kIds; ++k) {
        v1::Device out;
        const grpc::Status s = Create("T" + std::to_string(k), &out);
        if (s.ok()) {
          ++created;
        } else if (s.error_code() == grpc::StatusCode::ALREADY_EXISTS) {
          ++already;
        } else {
          ++other;
        }
      }
    });
  }
  for (std::thread& t : clients) t.join();
  EXPECT_EQ(created.load(), kIds);
  EXPECT_EQ(already.load(), (kClients - 1) * kIds);
  EXPECT_EQ(other.load(), 0);
}

TEST_F(FleetServiceTest, UpdatingAMissingDeviceIsNotFoundAndCreatesNothing) {
  v1::UpdateDeviceRequest request;
  request.mutable_device()->set_id("GHOST");
  request.mutable_device()->set_role(v1::DEVICE_ROLE_ANCHOR);
  v1::Device out;
  {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    const grpc::Status s = stub_->UpdateDevice(&context, request, &out);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message();
    EXPECT_NE(s.error_message().find("'GHOST'"), std::string::npos) << s.error_message();
  }
  grpc::ClientContext context;
  client::AttachToken(op_, context);
  v1::GetDeviceRequest get;
  get.set_id("GHOST");
  EXPECT_EQ(stub_->GetDevice(&context, get, &out).error_code(), grpc::StatusCode::NOT_FOUND);
  // And an update of a device that exists changes it.
  ASSERT_TRUE(Create("T9", &out).ok());
  request.mutable_device()->set_id("T9");
  grpc::ClientContext update;
  client::AttachToken(op_, update);
  ASSERT_TRUE(stub_->UpdateDevice(&update, request, &out).ok());
  EXPECT_EQ(out.role(), v1::DEVICE_ROLE_ANCHOR);
}

}  // namespace
}  // namespace uwb
