// The database as a file: one store at a time per file (the lock), mode 0600 for every file the
// store creates, and the refusal of a file or folder the process cannot write.
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::OpenAt;
using test::TempDir;
using ::testing::HasSubstr;

unsigned ModeOf(const std::string& path) {
  struct stat st;
  EXPECT_EQ(stat(path.c_str(), &st), 0) << path;
  return st.st_mode & 0777;
}

TEST(StorageDbFileTest, SecondStoreOnTheSameFileIsRefusedUntilTheFirstCloses) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  auto first = OpenAt(path);
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = OpenAt(path);
  ASSERT_FALSE(second.ok()) << "two stores on one file";
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition) << second.status();
  EXPECT_THAT(second.status().message(), HasSubstr(path));
  EXPECT_THAT(second.status().message(), HasSubstr(absl::StrCat("process ", getpid())));
  ASSERT_TRUE((*first)->Write({"gw", MakeSamples({"A", "B"}, 10, 1)}).ok())
      << "the refused open must not disturb the first store";
  first->reset();
  auto third = OpenAt(path);
  EXPECT_TRUE(third.ok()) << "the lock is released on close: " << third.status();
}

TEST(StorageDbFileTest, NewDatabaseFilesAreMode0600WhateverTheUmask) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  const mode_t old_umask = umask(022);
  auto store = OpenAt(path);
  umask(old_umask);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Write({"gw", MakeSamples({"A", "B"}, 10, 1)}).ok());
  for (const std::string& file : {path, path + "-wal", path + "-shm", path + ".lock"}) {
    EXPECT_EQ(ModeOf(file), 0600u) << file;
  }
}

// Opens `path` as a process that cannot write it. As root (where chmod does not deny writes) the
// open runs in a child that has dropped to uid/gid 65534 ("nobody"). Returns the status.
absl::Status OpenUnprivileged(const std::string& path) {
  if (geteuid() != 0) return OpenAt(path).status();
  int fds[2];
  if (pipe(fds) != 0) return absl::InternalError("pipe");
  const pid_t child = fork();
  if (child == 0) {
    close(fds[0]);
    if (setgid(65534) != 0 || setuid(65534) != 0) _exit(100);
    const absl::Status status = OpenAt(path).status();
    const std::string text = absl::StrCat(static_cast<int>(status.code()), " ", status.message());
    if (write(fds[1], text.data(), text.size()) < 0) _exit(101);
    _exit(0);
  }
  close(fds[1]);
  std::string text;
  char buffer[4096];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof(buffer))) > 0;) text.append(buffer, n);
  close(fds[0]);
  int wait_status = 0;
  waitpid(child, &wait_status, 0);
  if (WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 100) {
    return absl::UnimplementedError("cannot drop to uid 65534 here");
  }
  const size_t space = text.find(' ');
  if (space == std::string::npos) return absl::InternalError("child reported nothing: " + text);
  return absl::Status(static_cast<absl::StatusCode>(std::stoi(text.substr(0, space))),
                      text.substr(space + 1));
}

// A folder the unprivileged opener may enter, holding a valid store.
std::string MakeStoreIn(const std::string& folder) {
  std::filesystem::create_directories(folder);
  const std::string path = folder + "/uwb.db";
  auto store = OpenAt(path);
  EXPECT_TRUE(store.ok()) << store.status();
  if (store.ok()) {
    EXPECT_TRUE((*store)->Write({"gw", MakeSamples({"A", "B"}, 10, 1)}).ok());
  }
  return path;
}

TEST(StorageDbFileTest, ReadOnlyFileIsRefusedNamingThePathAndTheReason) {
  TempDir dir;
  std::filesystem::permissions(dir.File(""), std::filesystem::perms(0755));
  const std::string folder = dir.File("data");
  const std::string path = MakeStoreIn(folder);
  if (geteuid() == 0) {
    // The unprivileged child must own the folder (so only the file's mode is in its way).
    ASSERT_EQ(chown(folder.c_str(), 65534, 65534), 0);
    ASSERT_EQ(chown((path + ".lock").c_str(), 65534, 65534), 0);
  }
  ASSERT_EQ(chmod(path.c_str(), 0444), 0);
  const std::string before = test::ReadBytes(path);
  const absl::Status status = OpenUnprivileged(path);
  if (status.code() == absl::StatusCode::kUnimplemented) GTEST_SKIP() << status;
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_THAT(status.message(), HasSubstr(path));
  EXPECT_THAT(status.message(), HasSubstr("not writable"));
  EXPECT_THAT(status.message(), HasSubstr("Permission denied"));
  EXPECT_EQ(test::ReadBytes(path), before);
}

TEST(StorageDbFileTest, ReadOnlyFolderIsRefusedNamingTheFolder) {
  TempDir dir;
  std::filesystem::permissions(dir.File(""), std::filesystem::perms(0755));
  const std::string folder = dir.File("data");
  const std::string path = MakeStoreIn(folder);
  if (geteuid() == 0) {
    // The child owns the file but not the folder, which it may only read and enter.
    ASSERT_EQ(chown(path.c_str(), 65534, 65534), 0);
  }
  ASSERT_EQ(chmod(folder.c_str(), 0555), 0);
  const absl::Status status = OpenUnprivileged(path);
  chmod(folder.c_str(), 0755);  // so that TempDir can clean up
  if (status.code() == absl::StatusCode::kUnimplemented) GTEST_SKIP() << status;
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_THAT(status.message(), HasSubstr(absl::StrCat("folder '", folder, "' is not writable")));
}

}  // namespace
}  // namespace uwb::storage
