// Test support: HTTP/2 bytes a gRPC client never sends, for the negative tests of the gRPC edge.
// Two levels: RawExchange writes hand-made frames (a cut-short frame, garbage, a lying length)
// over a plain TCP socket and reports whether the server sent GOAWAY and closed; H2Call (with
// libnghttp2, UWB_HAVE_NGHTTP2) makes one well-formed HTTP/2 request with whatever headers and
// body bytes the test wants (a wrong content-type, a gRPC length prefix that lies) and decodes
// the answer's headers and trailers. Everything is bounded by a timeout, so a server that hangs
// fails the test instead of blocking it. Not thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace uwb::test {

inline constexpr std::string_view kHttp2Preface = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";

enum Http2FrameType : uint8_t {
  kDataFrame = 0x0,
  kHeadersFrame = 0x1,
  kRstStreamFrame = 0x3,
  kSettingsFrame = 0x4,
  kGoawayFrame = 0x7,
};
inline constexpr uint8_t kEndStream = 0x1, kEndHeaders = 0x4;

// One frame; `length` overrides the payload's true length in the header (a frame that lies).
std::string Http2Frame(uint8_t type, uint8_t flags, uint32_t stream, std::string_view payload,
                       std::optional<uint32_t> length = std::nullopt);

// An HPACK header block of literal fields (no indexing, no Huffman): what a decoder must accept.
std::string HpackBlock(const std::vector<std::pair<std::string, std::string>>& headers);

// The request headers of a gRPC call to `path` on 127.0.0.1:`port`.
std::vector<std::pair<std::string, std::string>> GrpcRequestHeaders(int port,
                                                                    const std::string& path,
                                                                    const std::string& token);

// A gRPC message: the 5-byte prefix (compressed flag, big-endian length) and `payload`;
// `length` overrides the length the prefix announces.
std::string GrpcMessage(std::string_view payload, bool compressed = false,
                        std::optional<uint32_t> length = std::nullopt);

struct RawReply {
  bool closed = false;                  // the server closed the connection (EOF or reset)
  std::optional<uint32_t> goaway_code;  // the error code of its GOAWAY, if it sent one
  std::vector<uint8_t> frame_types;     // every frame it sent, in order
};

// Connects to 127.0.0.1:`port`, writes `bytes`, optionally half-closes, then reads until the
// server closes or `timeout` passes.
RawReply RawExchange(int port, const std::string& bytes, bool half_close,
                     std::chrono::milliseconds timeout);

struct H2Reply {
  bool answered = false;  // the stream ended (with headers and trailers, or a reset)
  bool closed = false;    // the connection was closed
  uint32_t rst_code = 0;  // the stream's RST_STREAM error code (0: none)
  std::optional<uint32_t> goaway_code;
  std::map<std::string, std::string> headers;  // response headers and trailers together
  std::string body;                            // the DATA bytes

  // grpc-status as a number, or -1 when the answer carries none.
  int GrpcStatus() const;
  std::string GrpcMessageText() const;
};

// Whether this build has libnghttp2 (H2Call); without it, H2Call returns an empty reply.
bool HaveNghttp2();

// One request on a new connection: `headers` as given (pseudo-headers first), then `body` as
// DATA, ending the stream when `end_stream`. Waits for the answer at most `timeout`.
H2Reply H2Call(int port, const std::vector<std::pair<std::string, std::string>>& headers,
               const std::string& body, bool end_stream, std::chrono::milliseconds timeout);

}  // namespace uwb::test
