#include "server/http/api_routes.h"

#include <chrono>
#include <functional>

#include "absl/strings/str_cat.h"
#include "grpcpp/client_context.h"
#include "server/core/status_macros.h"
#include "server/edge/auth.h"
#include "server/http/json.h"
#include "server/http/query_params.h"
#include "server/http/reply.h"
#include "server/wire/status.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"
#include "uwb/v1/zones.pb.h"

namespace uwb::http {
namespace {

using Req = Request;
using Res = Response;

// Long enough for any read of the store; a stuck call must not hold a worker forever.
constexpr std::chrono::seconds kCallDeadline{30};

struct Stubs {
  explicit Stubs(const std::shared_ptr<grpc::Channel>& channel)
      : positioning(v1::Positioning::NewStub(channel)),
        fleet(v1::Fleet::NewStub(channel)),
        calibration(v1::Calibration::NewStub(channel)) {}
  std::unique_ptr<v1::Positioning::Stub> positioning;
  std::unique_ptr<v1::Fleet::Stub> fleet;
  std::unique_ptr<v1::Calibration::Stub> calibration;
};

// Calls one gRPC method with the HTTP request's credentials: the response message, or the
// method's status.
template <class Response, class Request, class Call>
absl::StatusOr<Response> Invoke(const Req& http, const Request& request, Call call) {
  grpc::ClientContext context;
  context.AddMetadata(std::string(edge::kHttpPeerMetadata), PeerOf(http));
  if (http.has_header("Authorization")) {
    // The pre-routing check refused such a header already; gRPC would abort on it.
    const std::string authorization = http.get_header_value("Authorization");
    UWB_RETURN_IF_ERROR(edge::CheckAuthorizationBytes(authorization));
    context.AddMetadata("authorization", authorization);
  }
  context.set_deadline(std::chrono::system_clock::now() + kCallDeadline);
  Response response;
  const grpc::Status status = call(&context, request, &response);
  if (!status.ok()) return wire::FromGrpcStatus(status);
  return response;
}

template <class Response>
void Reply(Res& res, const absl::StatusOr<Response>& response, int ok_status = 200) {
  if (!response.ok()) return ReplyError(res, response.status());
  ReplyJson(res, ok_status, MessageJson(*response));
}

// A handler that may fail before any call: bad parameters or body become the error reply.
using FallibleHandler = std::function<absl::Status(const Req&, Res&)>;
Handler Guard(FallibleHandler handler) {
  return [handler = std::move(handler)](const Req& req, Res& res) {
    if (absl::Status s = handler(req, res); !s.ok()) ReplyError(res, s);
  };
}

absl::StatusOr<int64_t> JobIdOf(const Req& req) {
  return ParseIntParam("job id in the path", req.matches[1], 1, INT64_MAX);
}

absl::Status ParseBody(const Req& req, google::protobuf::Message* message) {
  if (req.body.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(req.method, " ", req.path, " needs a JSON ",
                                                   message->GetDescriptor()->full_name(),
                                                   " as its body"));
  }
  return ParseMessageJson(req.body, message);
}

// The id in the path names the resource; a body naming another one is a mistake.
absl::Status TakePathId(const Req& req, std::string* body_id) {
  const std::string path_id = req.matches[1];
  if (!body_id->empty() && *body_id != path_id) {
    return absl::InvalidArgumentError(
        absl::StrCat("the body's id '", *body_id, "' differs from the path's '", path_id, "'"));
  }
  *body_id = path_id;
  return absl::OkStatus();
}

// `limit` of a list: at most this many in the answer (the service coerces it to its maximum).
template <class Request>
absl::Status TakeLimit(const Req& req, Request* request) {
  if (req.has_param("limit")) {
    UWB_ASSIGN_OR_RETURN(int64_t limit,
                         ParseIntParam("limit", req.get_param_value("limit"), 0, INT64_MAX));
    request->set_limit(limit);
  }
  return absl::OkStatus();
}

// `from` and `to` (RFC 3339 or Unix ns) and `limit` of a history query (a track, zone events).
template <class Request>
absl::Status TakeTimeWindow(const Req& req, Request* request) {
  if (req.has_param("from")) {
    UWB_ASSIGN_OR_RETURN(int64_t from, ParseTimeParam("from", req.get_param_value("from")));
    request->set_from_ns(from);
  }
  if (req.has_param("to")) {
    UWB_ASSIGN_OR_RETURN(int64_t to, ParseTimeParam("to", req.get_param_value("to")));
    request->set_to_ns(to);
  }
  return TakeLimit(req, request);
}

// `page_token`: the previous answer's next_page_token (the service checks it).
template <class Request>
void TakePageToken(const Req& req, Request* request) {
  if (req.has_param("page_token")) request->set_page_token(req.get_param_value("page_token"));
}

}  // namespace

void RegisterApiRoutes(Router& server, std::shared_ptr<grpc::Channel> channel) {
  auto stubs = std::make_shared<Stubs>(channel);
  // Every handler holds `stubs`, so they live as long as the server's handlers.
  const auto keep = Guard;
  const char* kId = "([^/]+)";
  const std::string devices = "/api/v1/devices", gateways = "/api/v1/gateways",
                    jobs = "/api/v1/calibration/jobs", positions = "/api/v1/positions",
                    zones = "/api/v1/zones";

  // Positioning (viewer, operator).
  server.Get(positions, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {"limit", "page_token"}); !s.ok()) return s;
               v1::ListLatestRequest request;
               UWB_RETURN_IF_ERROR(TakeLimit(req, &request));
               TakePageToken(req, &request);
               Reply(res,
                     Invoke<v1::ListLatestResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->positioning->ListLatest(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Get(positions + "/" + kId, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               v1::GetLatestRequest request;
               request.set_tag_id(req.matches[1]);
               Reply(res, Invoke<v1::TagPosition>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->positioning->GetLatest(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Get(positions + "/" + kId + "/track", keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {"from", "to", "limit", "page_token"}); !s.ok()) {
                 return s;
               }
               v1::GetTrackRequest request;
               request.set_tag_id(req.matches[1]);
               if (auto s = TakeTimeWindow(req, &request); !s.ok()) return s;
               TakePageToken(req, &request);
               Reply(res,
                     Invoke<v1::GetTrackResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->positioning->GetTrack(c, r, p);
                     }));
               return absl::OkStatus();
             }));

  // Fleet: reads viewer or operator, writes operator.
  server.Get(devices, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {"role", "limit", "page_token"}); !s.ok()) return s;
               v1::ListDevicesRequest request;
               UWB_RETURN_IF_ERROR(TakeLimit(req, &request));
               TakePageToken(req, &request);
               if (req.has_param("role")) {
                 const std::string role = req.get_param_value("role");
                 if (role == "anchor") {
                   request.set_role(v1::DEVICE_ROLE_ANCHOR);
                 } else if (role == "tag") {
                   request.set_role(v1::DEVICE_ROLE_TAG);
                 } else {
                   return absl::InvalidArgumentError(absl::StrCat(
                       "query parameter role='", role, "' is not accepted; use anchor or tag"));
                 }
               }
               Reply(res,
                     Invoke<v1::ListDevicesResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->ListDevices(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Post(devices, keep([stubs](const Req& req, Res& res) {
                v1::CreateDeviceRequest request;
                if (auto s = CheckParams(req, {}); !s.ok()) return s;
                if (auto s = ParseBody(req, request.mutable_device()); !s.ok()) return s;
                Reply(res,
                      Invoke<v1::Device>(req, request,
                                         [&](auto* c, auto& r, auto* p) {
                                           return stubs->fleet->CreateDevice(c, r, p);
                                         }),
                      201);
                return absl::OkStatus();
              }));
  server.Get(devices + "/" + kId, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               v1::GetDeviceRequest request;
               request.set_id(req.matches[1]);
               Reply(res, Invoke<v1::Device>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->GetDevice(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Put(devices + "/" + kId, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               v1::UpdateDeviceRequest request;
               if (auto s = ParseBody(req, request.mutable_device()); !s.ok()) return s;
               if (auto s = TakePathId(req, request.mutable_device()->mutable_id()); !s.ok()) {
                 return s;
               }
               Reply(res, Invoke<v1::Device>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->UpdateDevice(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Delete(
      devices + "/" + kId, keep([stubs](const Req& req, Res& res) {
        if (auto s = CheckParams(req, {}); !s.ok()) return s;
        v1::DeleteDeviceRequest request;
        request.set_id(req.matches[1]);
        Reply(res, Invoke<v1::DeleteDeviceResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                return stubs->fleet->DeleteDevice(c, r, p);
              }));
        return absl::OkStatus();
      }));
  server.Get(gateways, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {"limit", "page_token"}); !s.ok()) return s;
               v1::ListGatewaysRequest request;
               UWB_RETURN_IF_ERROR(TakeLimit(req, &request));
               TakePageToken(req, &request);
               Reply(res,
                     Invoke<v1::ListGatewaysResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->ListGateways(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Get(gateways + "/" + kId, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               v1::GetGatewayRequest request;
               request.set_id(req.matches[1]);
               Reply(res, Invoke<v1::Gateway>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->GetGateway(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Put(gateways + "/" + kId, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               v1::UpsertGatewayRequest request;
               if (auto s = ParseBody(req, request.mutable_gateway()); !s.ok()) return s;
               if (auto s = TakePathId(req, request.mutable_gateway()->mutable_id()); !s.ok()) {
                 return s;
               }
               Reply(res, Invoke<v1::Gateway>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->UpsertGateway(c, r, p);
                     }));
               return absl::OkStatus();
             }));

  // Zones: reads viewer or operator, writes operator (the Fleet service's zone methods).
  server.Get(zones, keep([stubs](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {"limit", "page_token"}); !s.ok()) return s;
               v1::ListZonesRequest request;
               UWB_RETURN_IF_ERROR(TakeLimit(req, &request));
               TakePageToken(req, &request);
               Reply(res,
                     Invoke<v1::ListZonesResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                       return stubs->fleet->ListZones(c, r, p);
                     }));
               return absl::OkStatus();
             }));
  server.Post(zones, keep([stubs](const Req& req, Res& res) {
                if (auto s = CheckParams(req, {}); !s.ok()) return s;
                v1::CreateZoneRequest request;
                if (auto s = ParseBody(req, request.mutable_zone()); !s.ok()) return s;
                Reply(res,
                      Invoke<v1::Zone>(req, request,
                                       [&](auto* c, auto& r, auto* p) {
                                         return stubs->fleet->CreateZone(c, r, p);
                                       }),
                      201);
                return absl::OkStatus();
              }));
  server.Delete(
      zones + "/" + kId, keep([stubs](const Req& req, Res& res) {
        if (auto s = CheckParams(req, {}); !s.ok()) return s;
        v1::DeleteZoneRequest request;
        request.set_id(req.matches[1]);
        Reply(res, Invoke<v1::DeleteZoneResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                return stubs->fleet->DeleteZone(c, r, p);
              }));
        return absl::OkStatus();
      }));
  server.Get(
      "/api/v1/zone-events", keep([stubs](const Req& req, Res& res) {
        if (auto s = CheckParams(req, {"zone_id", "tag_id", "from", "to", "limit", "page_token"});
            !s.ok()) {
          return s;
        }
        v1::ListZoneEventsRequest request;
        if (req.has_param("zone_id")) request.set_zone_id(req.get_param_value("zone_id"));
        if (req.has_param("tag_id")) request.set_tag_id(req.get_param_value("tag_id"));
        if (auto s = TakeTimeWindow(req, &request); !s.ok()) return s;
        TakePageToken(req, &request);
        Reply(res, Invoke<v1::ListZoneEventsResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                return stubs->fleet->ListZoneEvents(c, r, p);
              }));
        return absl::OkStatus();
      }));

  // Calibration: reads viewer or operator (device-config also gateway), the rest operator.
  server.Get(
      jobs, keep([stubs](const Req& req, Res& res) {
        if (auto s = CheckParams(req, {"limit", "page_token"}); !s.ok()) return s;
        v1::ListJobsRequest request;
        if (req.has_param("limit")) {
          UWB_ASSIGN_OR_RETURN(int64_t limit,
                               ParseIntParam("limit", req.get_param_value("limit"), 0, INT32_MAX));
          request.set_limit(static_cast<int32_t>(limit));
        }
        TakePageToken(req, &request);
        Reply(res, Invoke<v1::ListJobsResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                return stubs->calibration->ListJobs(c, r, p);
              }));
        return absl::OkStatus();
      }));
  server.Post(jobs, keep([stubs](const Req& req, Res& res) {
                if (auto s = CheckParams(req, {}); !s.ok()) return s;
                v1::StartCalibrationRequest request;
                if (auto s = ParseBody(req, &request); !s.ok()) return s;
                Reply(res,
                      Invoke<v1::CalibrationJob>(req, request,
                                                 [&](auto* c, auto& r, auto* p) {
                                                   return stubs->calibration->StartCalibration(c, r,
                                                                                               p);
                                                 }),
                      201);
                return absl::OkStatus();
              }));
  auto get_job = [stubs](const Req& req) -> absl::StatusOr<v1::CalibrationJob> {
    UWB_ASSIGN_OR_RETURN(int64_t id, JobIdOf(req));
    v1::GetJobRequest request;
    request.set_job_id(id);
    return Invoke<v1::CalibrationJob>(req, request, [&](auto* c, auto& r, auto* p) {
      return stubs->calibration->GetJob(c, r, p);
    });
  };
  server.Get(jobs + "/([0-9]+)", keep([get_job](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               absl::StatusOr<v1::CalibrationJob> job = get_job(req);
               if (!job.ok()) return job.status();
               Reply(res, job);
               return absl::OkStatus();
             }));
  server.Get(jobs + "/([0-9]+)/report", keep([get_job](const Req& req, Res& res) {
               if (auto s = CheckParams(req, {}); !s.ok()) return s;
               absl::StatusOr<v1::CalibrationJob> job = get_job(req);
               if (!job.ok()) return job.status();
               if (!job->has_report()) {
                 return absl::FailedPreconditionError(absl::StrCat(
                     "calibration job ", job->job_id(), " has no report: its status is ",
                     v1::JobStatus_Name(job->status()), " (only a succeeded job has one)"));
               }
               ReplyJson(res, 200, MessageJson(job->report()));
               return absl::OkStatus();
             }));
  server.Post(jobs + "/([0-9]+)/cancel", keep([stubs](const Req& req, Res& res) {
                if (auto s = CheckParams(req, {}); !s.ok()) return s;
                UWB_ASSIGN_OR_RETURN(int64_t id, JobIdOf(req));
                v1::CancelJobRequest request;
                request.set_job_id(id);
                Reply(res, Invoke<v1::CalibrationJob>(req, request, [&](auto* c, auto& r, auto* p) {
                        return stubs->calibration->CancelJob(c, r, p);
                      }));
                return absl::OkStatus();
              }));
  server.Post(jobs + "/([0-9]+)/activate", keep([stubs](const Req& req, Res& res) {
                if (auto s = CheckParams(req, {"force"}); !s.ok()) return s;
                UWB_ASSIGN_OR_RETURN(int64_t id, JobIdOf(req));
                v1::ActivateCalibrationRequest request;
                request.set_job_id(id);
                if (req.has_param("force")) {
                  const std::string force = req.get_param_value("force");
                  if (force != "true" && force != "false") {
                    return absl::InvalidArgumentError(absl::StrCat(
                        "query parameter force='", force, "' is not accepted; use true or false"));
                  }
                  request.set_force(force == "true");
                }
                Reply(res, Invoke<v1::ActivateCalibrationResponse>(
                               req, request, [&](auto* c, auto& r, auto* p) {
                                 return stubs->calibration->ActivateCalibration(c, r, p);
                               }));
                return absl::OkStatus();
              }));
  server.Get(
      "/api/v1/calibration/device-config", keep([stubs](const Req& req, Res& res) {
        if (auto s = CheckParams(req, {"job_id", "device"}, {"device"}); !s.ok()) return s;
        v1::GetDeviceConfigRequest request;
        if (req.has_param("job_id")) {
          UWB_ASSIGN_OR_RETURN(
              int64_t id, ParseIntParam("job_id", req.get_param_value("job_id"), 1, INT64_MAX));
          request.set_job_id(id);
        }
        for (size_t k = 0; k < req.get_param_value_count("device"); ++k) {
          request.add_devices(req.get_param_value("device", k));
        }
        Reply(res,
              Invoke<v1::GetDeviceConfigResponse>(req, request, [&](auto* c, auto& r, auto* p) {
                return stubs->calibration->GetDeviceConfig(c, r, p);
              }));
        return absl::OkStatus();
      }));
}

}  // namespace uwb::http
