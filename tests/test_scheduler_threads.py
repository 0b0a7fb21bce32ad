"""The threaded default runs partitions with the native thread limits of a Dask worker (one BLAS/OpenMP thread,
one OpenCV thread)."""

from __future__ import annotations

from threadpoolctl import threadpool_info, threadpool_limits

from pipeline.scheduler import DaskMap, SchedulerSpec


def _blas_threads(_item: int) -> int:
    """The largest thread count of the pthreads-threaded BLAS libraries loaded here (NumPy's and SciPy's).

    An OpenMP-threaded BLAS (faiss's) keeps its count per calling thread, which no limit set around the map
    reaches from another thread; the stages that call OpenMP code pin it themselves (stages.common.ground)."""
    return max(i["num_threads"] for i in threadpool_info()
               if i["user_api"] == "blas" and i.get("threading_layer") == "pthreads")


def test_threaded_partitions_see_one_blas_thread_and_the_limit_is_restored_after():
    import numpy  # noqa: F401  (loads its BLAS, so threadpoolctl sees one)

    with threadpool_limits(limits=2, user_api="blas"):
        seen = DaskMap(SchedulerSpec("threads", 2))(_blas_threads, [0, 1, 2, 3])
        after = _blas_threads(0)
    assert seen == [1, 1, 1, 1]
    assert after == 2


def _opencv_threads(_item: int) -> int:
    import cv2

    return cv2.getNumThreads()


def test_threaded_partitions_see_one_opencv_thread_and_the_count_is_restored_after():
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        seen = DaskMap(SchedulerSpec("threads", 2))(_opencv_threads, [0, 1, 2, 3])
        after = cv2.getNumThreads()
    finally:
        cv2.setNumThreads(before)
    assert seen == [1, 1, 1, 1]
    assert after == 2
