# Mount bookkeeping shared by the chroot scripts (sourced, not run): every mount made with
# mount_at is recorded, and unmount_all releases them deepest first (lazily if busy), so
# nothing stays mounted inside a chroot tree that may later be deleted.
MOUNTS=()

mount_at() {  # mount_at <absolute target> <mount args...>
    local target="$1"; shift
    mkdir -p "$target"
    mount "$@" "$target"
    MOUNTS+=("$target")
}

unmount_all() {
    local i
    for ((i = ${#MOUNTS[@]} - 1; i >= 0; i--)); do
        umount "${MOUNTS[i]}" 2>/dev/null || umount -l "${MOUNTS[i]}" 2>/dev/null || true
    done
    MOUNTS=()
}
