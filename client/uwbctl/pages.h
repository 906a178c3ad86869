// Lists the server answers a page at a time (devices, gateways, jobs, zones, zone events, tags'
// newest fixes, tracks), read whole or up to a count: page after page, following each page's
// next_page_token until there is none.
#pragma once

#include <cstdint>

#include "absl/status/status.h"

namespace uwb::uwbctl {

// Calls `call_page(request, &page)` with each page's token, until the last page or until `want`
// items (0: all) are in `all`. `items_of(response)` is the response's repeated field; the first
// page's other fields (a tracker's counters) are kept.
template <class Request, class Response, class CallPage, class ItemsOf>
absl::Status ReadPages(Request request, CallPage call_page, ItemsOf items_of, Response* all,
                       int64_t want = 0) {
  bool first = true;
  do {
    Response page;
    if (absl::Status s = call_page(request, &page); !s.ok()) return s;
    request.set_page_token(page.next_page_token());
    if (first) {
      *all = std::move(page);
      first = false;
    } else {
      for (auto& item : *items_of(page)) *items_of(*all)->Add() = std::move(item);
    }
    if (want > 0 && items_of(*all)->size() >= want) {
      while (items_of(*all)->size() > want) items_of(*all)->RemoveLast();
      break;
    }
  } while (!request.page_token().empty());
  all->clear_next_page_token();
  return absl::OkStatus();
}

}  // namespace uwb::uwbctl
