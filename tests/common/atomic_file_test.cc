#include "common/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <set>
#include <string>

namespace pb {
namespace {

namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pb_atomic_file_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  // Names in the test folder, to prove no temporary survives.
  std::set<std::string> Listing() const {
    std::set<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir_)) names.insert(entry.path().filename());
    return names;
  }

  fs::path dir_;
};

TEST_F(AtomicFileTest, WriteThenReadRoundTripsBinaryBytes) {
  const std::string bytes("a\0b\r\n\xff\x00z", 8);
  ASSERT_TRUE(WriteFileAtomic(Path("f.bin"), bytes).ok());
  absl::StatusOr<std::string> back = ReadFile(Path("f.bin"));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, bytes);
  EXPECT_EQ(Listing(), std::set<std::string>{"f.bin"});
}

TEST_F(AtomicFileTest, OverwriteReplacesTheWholeFile) {
  ASSERT_TRUE(WriteFileAtomic(Path("f.txt"), std::string(1000, 'x')).ok());
  ASSERT_TRUE(WriteFileAtomic(Path("f.txt"), "short").ok());
  EXPECT_EQ(*ReadFile(Path("f.txt")), "short");  // no tail of the longer old content
  ASSERT_TRUE(WriteFileAtomic(Path("f.txt"), "").ok());
  EXPECT_EQ(*ReadFile(Path("f.txt")), "");
  EXPECT_EQ(Listing(), std::set<std::string>{"f.txt"});
}

TEST_F(AtomicFileTest, TemporaryLivesBesideTheTarget) {
  // rename() is only atomic within one file system, so the temporary must share the folder.
  const std::string path = Path("out.glb");
  const std::string tmp = TempPathFor(path);
  EXPECT_NE(tmp, path);
  EXPECT_EQ(fs::path(tmp).parent_path(), fs::path(path).parent_path());
}

TEST_F(AtomicFileTest, MissingFolderFailsAndCreatesNothing) {
  const std::string path = Path("no/such/folder/f.txt");
  const absl::Status status = WriteFileAtomic(path, "data");
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("no/such/folder"), std::string::npos) << status;
  EXPECT_TRUE(Listing().empty());
}

// Tests run as root, where permissions stop nothing; a folder in the way fails for anyone.
TEST_F(AtomicFileTest, TargetThatIsAFolderFailsAndLeavesNoTemporary) {
  fs::create_directories(Path("taken/inner"));
  EXPECT_FALSE(WriteFileAtomic(Path("taken"), "data").ok());
  EXPECT_TRUE(fs::is_directory(Path("taken/inner")));
  EXPECT_EQ(Listing(), std::set<std::string>{"taken"});
}

TEST_F(AtomicFileTest, FailedWriteLeavesTheOldFileUntouched) {
  const std::string path = Path("keep.txt");
  ASSERT_TRUE(WriteFileAtomic(path, "old content").ok());
  // Block the temporary's name so the new write cannot start.
  fs::create_directories(TempPathFor(path));
  EXPECT_FALSE(WriteFileAtomic(path, "new").ok());
  EXPECT_EQ(*ReadFile(path), "old content");
}

TEST_F(AtomicFileTest, ReadFileReportsMissingFilesAndFolders) {
  const absl::StatusOr<std::string> missing = ReadFile(Path("missing.txt"));
  ASSERT_FALSE(missing.ok());
  EXPECT_TRUE(absl::IsNotFound(missing.status())) << missing.status();
  EXPECT_NE(missing.status().message().find("missing.txt"), std::string::npos);
  // A folder opens as a stream on Linux but cannot be read; that must not look like an empty file.
  EXPECT_FALSE(ReadFile(dir_.string()).ok());
}

TEST_F(AtomicFileTest, EnsureWritableDirCreatesParentsAndRejectsFiles) {
  EXPECT_TRUE(EnsureWritableDir(Path("a/b/c")).ok());
  EXPECT_TRUE(fs::is_directory(Path("a/b/c")));
  EXPECT_TRUE(EnsureWritableDir(Path("a/b/c")).ok());  // idempotent
  ASSERT_TRUE(WriteFileAtomic(Path("file"), "x").ok());
  EXPECT_FALSE(EnsureWritableDir(Path("file")).ok());
  EXPECT_FALSE(EnsureWritableDir(Path("file/sub")).ok());
}

}  // namespace
}  // namespace pb
