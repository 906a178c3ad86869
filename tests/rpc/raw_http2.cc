#include "tests/rpc/raw_http2.h"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdlib>

#include "absl/strings/str_cat.h"

#ifdef UWB_HAVE_NGHTTP2
#include <nghttp2/nghttp2.h>
#endif

namespace uwb::test {
namespace {

using Clock = std::chrono::steady_clock;

void PutBigEndian(std::string* out, uint32_t value, int bytes) {
  for (int k = bytes - 1; k >= 0; --k) out->push_back(static_cast<char>((value >> (8 * k)) & 0xff));
}

// A connected loopback socket, or -1.
int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = htons(static_cast<uint16_t>(port));
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    close(fd);
    return -1;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return fd;
}

bool WriteAll(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

// Waits for bytes until `end`; the bytes read, empty with *closed set at EOF or reset, empty
// without it at the timeout.
std::string ReadSome(int fd, Clock::time_point end, bool* closed) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now());
  pollfd p{fd, POLLIN, 0};
  if (left.count() <= 0 || poll(&p, 1, static_cast<int>(left.count())) <= 0) return "";
  char buffer[16384];
  const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
  if (n <= 0) {
    *closed = true;
    return "";
  }
  return std::string(buffer, static_cast<size_t>(n));
}

}  // namespace

std::string Http2Frame(uint8_t type, uint8_t flags, uint32_t stream, std::string_view payload,
                       std::optional<uint32_t> length) {
  std::string frame;
  PutBigEndian(&frame, length.value_or(static_cast<uint32_t>(payload.size())), 3);
  frame.push_back(static_cast<char>(type));
  frame.push_back(static_cast<char>(flags));
  PutBigEndian(&frame, stream & 0x7fffffff, 4);
  frame.append(payload);
  return frame;
}

std::string HpackBlock(const std::vector<std::pair<std::string, std::string>>& headers) {
  std::string block;
  for (const auto& [name, value] : headers) {
    if (name.size() > 126 || value.size() > 126) std::abort();  // one-byte lengths only
    block.push_back('\0');  // literal header field without indexing, new name
    block.push_back(static_cast<char>(name.size()));
    block += name;
    block.push_back(static_cast<char>(value.size()));
    block += value;
  }
  return block;
}

std::vector<std::pair<std::string, std::string>> GrpcRequestHeaders(int port,
                                                                    const std::string& path,
                                                                    const std::string& token) {
  std::vector<std::pair<std::string, std::string>> headers = {
      {":method", "POST"},
      {":scheme", "http"},
      {":path", path},
      {":authority", absl::StrCat("127.0.0.1:", port)},
      {"content-type", "application/grpc"},
      {"te", "trailers"},
      {"grpc-timeout", "5S"}};
  if (!token.empty()) headers.emplace_back("authorization", absl::StrCat("Bearer ", token));
  return headers;
}

std::string GrpcMessage(std::string_view payload, bool compressed, std::optional<uint32_t> length) {
  std::string message(1, compressed ? '\1' : '\0');
  PutBigEndian(&message, length.value_or(static_cast<uint32_t>(payload.size())), 4);
  message.append(payload);
  return message;
}

RawReply RawExchange(int port, const std::string& bytes, bool half_close,
                     std::chrono::milliseconds timeout) {
  RawReply reply;
  const int fd = Connect(port);
  if (fd < 0) return reply;
  const Clock::time_point end = Clock::now() + timeout;
  if (WriteAll(fd, bytes) && half_close) shutdown(fd, SHUT_WR);
  std::string received;
  while (!reply.closed && Clock::now() < end) received += ReadSome(fd, end, &reply.closed);
  close(fd);
  // The server's frames, for the GOAWAY among them.
  for (size_t at = 0; at + 9 <= received.size();) {
    const auto byte = [&](size_t k) { return static_cast<uint8_t>(received[at + k]); };
    const uint32_t length = (byte(0) << 16) | (byte(1) << 8) | byte(2);
    reply.frame_types.push_back(byte(3));
    if (byte(3) == kGoawayFrame && at + 9 + 8 <= received.size()) {
      reply.goaway_code = (byte(13) << 24) | (byte(14) << 16) | (byte(15) << 8) | byte(16);
    }
    at += 9 + length;
  }
  return reply;
}

int H2Reply::GrpcStatus() const {
  auto it = headers.find("grpc-status");
  return it == headers.end() ? -1 : std::atoi(it->second.c_str());
}

std::string H2Reply::GrpcMessageText() const {
  auto it = headers.find("grpc-message");
  return it == headers.end() ? "" : it->second;
}

#ifndef UWB_HAVE_NGHTTP2

bool HaveNghttp2() { return false; }

H2Reply H2Call(int, const std::vector<std::pair<std::string, std::string>>&, const std::string&,
               bool, std::chrono::milliseconds) {
  return {};
}

#else

bool HaveNghttp2() { return true; }

namespace {

struct CallState {
  int fd = -1;
  std::string body;
  size_t sent = 0;
  bool end_stream = true;
  int32_t stream = 0;
  H2Reply reply;
};

ssize_t OnSend(nghttp2_session*, const uint8_t* data, size_t length, int, void* user) {
  auto* state = static_cast<CallState*>(user);
  return WriteAll(state->fd, std::string_view(reinterpret_cast<const char*>(data), length))
             ? static_cast<ssize_t>(length)
             : static_cast<ssize_t>(NGHTTP2_ERR_CALLBACK_FAILURE);
}

int OnHeader(nghttp2_session*, const nghttp2_frame*, const uint8_t* name, size_t name_length,
             const uint8_t* value, size_t value_length, uint8_t, void* user) {
  static_cast<CallState*>(user)
      ->reply.headers[std::string(reinterpret_cast<const char*>(name), name_length)] =
      std::string(reinterpret_cast<const char*>(value), value_length);
  return 0;
}

int OnData(nghttp2_session*, uint8_t, int32_t, const uint8_t* data, size_t length, void* user) {
  static_cast<CallState*>(user)->reply.body.append(reinterpret_cast<const char*>(data), length);
  return 0;
}

int OnStreamClose(nghttp2_session*, int32_t stream, uint32_t error_code, void* user) {
  auto* state = static_cast<CallState*>(user);
  if (stream == state->stream) {
    state->reply.answered = true;
    state->reply.rst_code = error_code;
  }
  return 0;
}

int OnFrame(nghttp2_session*, const nghttp2_frame* frame, void* user) {
  if (frame->hd.type == NGHTTP2_GOAWAY) {
    static_cast<CallState*>(user)->reply.goaway_code = frame->goaway.error_code;
  }
  return 0;
}

ssize_t ReadBody(nghttp2_session*, int32_t, uint8_t* buffer, size_t length, uint32_t* flags,
                 nghttp2_data_source* source, void*) {
  auto* state = static_cast<CallState*>(source->ptr);
  const size_t n = std::min(length, state->body.size() - state->sent);
  std::copy_n(state->body.data() + state->sent, n, buffer);
  state->sent += n;
  if (state->sent == state->body.size()) {
    if (!state->end_stream) {
      if (n == 0) return NGHTTP2_ERR_DEFERRED;  // the stream stays open, as a slow client's
    } else {
      *flags |= NGHTTP2_DATA_FLAG_EOF;
    }
  }
  return static_cast<ssize_t>(n);
}

}  // namespace

H2Reply H2Call(int port, const std::vector<std::pair<std::string, std::string>>& headers,
               const std::string& body, bool end_stream, std::chrono::milliseconds timeout) {
  CallState state;
  state.fd = Connect(port);
  if (state.fd < 0) return state.reply;
  state.body = body;
  state.end_stream = end_stream;

  nghttp2_session_callbacks* callbacks = nullptr;
  nghttp2_session_callbacks_new(&callbacks);
  nghttp2_session_callbacks_set_send_callback(callbacks, OnSend);
  nghttp2_session_callbacks_set_on_header_callback(callbacks, OnHeader);
  nghttp2_session_callbacks_set_on_data_chunk_recv_callback(callbacks, OnData);
  nghttp2_session_callbacks_set_on_stream_close_callback(callbacks, OnStreamClose);
  nghttp2_session_callbacks_set_on_frame_recv_callback(callbacks, OnFrame);
  nghttp2_session* session = nullptr;
  nghttp2_session_client_new(&session, callbacks, &state);
  nghttp2_session_callbacks_del(callbacks);

  nghttp2_submit_settings(session, NGHTTP2_FLAG_NONE, nullptr, 0);
  std::vector<nghttp2_nv> nv;
  for (const auto& [name, value] : headers) {
    nv.push_back({reinterpret_cast<uint8_t*>(const_cast<char*>(name.data())),
                  reinterpret_cast<uint8_t*>(const_cast<char*>(value.data())), name.size(),
                  value.size(), NGHTTP2_NV_FLAG_NONE});
  }
  nghttp2_data_provider provider{};
  provider.source.ptr = &state;
  provider.read_callback = ReadBody;
  state.stream = nghttp2_submit_request(session, nullptr, nv.data(), nv.size(), &provider, nullptr);

  const Clock::time_point end = Clock::now() + timeout;
  while (!state.reply.answered && !state.reply.closed && Clock::now() < end) {
    if (nghttp2_session_send(session) != 0) break;
    const std::string bytes = ReadSome(
        state.fd, std::min(end, Clock::now() + std::chrono::milliseconds(50)), &state.reply.closed);
    if (!bytes.empty() &&
        nghttp2_session_mem_recv(session, reinterpret_cast<const uint8_t*>(bytes.data()),
                                 bytes.size()) < 0) {
      break;
    }
  }
  nghttp2_session_del(session);
  close(state.fd);
  return state.reply;
}

#endif

}  // namespace uwb::test
